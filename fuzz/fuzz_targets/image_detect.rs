//! `overcam::fuzzing::image_detect` (its doc says what is fed and checked).
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| overcam::fuzzing::image_detect(data));
