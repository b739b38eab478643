//! The library's integration tests, in three binaries (`tests/crosscheck.rs`, `tests/truth.rs`,
//! `tests/repo.rs` at the workspace root). A crate of its own so that its build script can mark
//! the tests whose OpenCV fixtures or data are missing as ignored without rebuilding the
//! library when the fixtures change. This file is empty: a package needs one target besides
//! its tests.
