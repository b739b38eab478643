//! The repository's own rules and the library's runtime pieces: one-way layers, the library's
//! dependency tree, the shipped calibrations, fuzz regressions, scheduling plans and the pose
//! server.
//!
//! One test binary per group (fewer link steps than one per file); each module is a file of
//! `tests/`. Filter by module: `cargo test -p overcam-tests --test repo -- calib_shipped::`.

#[path = "common/mod.rs"]
mod common;

#[path = "calib_shipped.rs"]
mod calib_shipped;
#[path = "fuzz_regressions.rs"]
mod fuzz_regressions;
#[path = "layers.rs"]
mod layers;
#[path = "localize_server.rs"]
mod localize_server;
#[path = "schedule_plans.rs"]
mod schedule_plans;
#[path = "server_load.rs"]
mod server_load;
#[path = "workspace.rs"]
mod workspace;
