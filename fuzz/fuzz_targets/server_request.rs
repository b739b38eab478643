//! `overcam::fuzzing::server_request` (its doc says what is fed and checked).
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| overcam::fuzzing::server_request(data));
