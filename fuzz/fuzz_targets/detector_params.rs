//! `overcam::fuzzing::detector_params` (its doc says what is fed and checked).
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| overcam::fuzzing::detector_params(data));
