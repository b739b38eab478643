//! `overcam::fuzzing::calib_files` (its doc says what is fed and checked).
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| overcam::fuzzing::calib_files(data));
