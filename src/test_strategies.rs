//! The proptest strategies that more than one test file draws from, in one place: a case that
//! finds a bug in one stage is then drawn the same way in the others. Only proptest and nalgebra
//! are named here, so the simulator crate and the integration tests (`tests/common`) include
//! this file by path; every test draws from the fixed seed of [`crate::test_seed`] (or the
//! including crate's copy of it).
#![allow(dead_code)]

use nalgebra::Vector3;
use proptest::prelude::*;
use std::f64::consts::PI;

/// Any finite `f64`, subnormals and both zeros included (file formats must keep every digit).
pub fn finite() -> impl Strategy<Value = f64> {
    use proptest::num::f64::{NEGATIVE, NORMAL, POSITIVE, SUBNORMAL, ZERO};
    POSITIVE | NEGATIVE | NORMAL | SUBNORMAL | ZERO
}

/// Any finite `f64` above zero, subnormals included.
pub fn positive() -> impl Strategy<Value = f64> {
    use proptest::num::f64::{NORMAL, POSITIVE, SUBNORMAL};
    POSITIVE | NORMAL | SUBNORMAL
}

/// A Kannala-Brandt coefficient whose every digit matters: any sign and mantissa, scaled into
/// [0.5, 1) · 2^-shift for a shift in `shifts`. |k| < 1 keeps θ_d rising well past the 20° that
/// `Distortion::fisheye` requires (the slope at 20° is at least 0.54).
pub fn kb_coefficient(shifts: std::ops::Range<u64>) -> impl Strategy<Value = f64> {
    (any::<u64>(), shifts).prop_map(|(bits, shift)| {
        let sign_and_mantissa = bits & (1 << 63 | ((1 << 52) - 1));
        f64::from_bits(sign_and_mantissa | (1022 - shift) << 52)
    })
}

/// A unit vector, uniform on the sphere (uniform height, uniform azimuth).
pub fn unit_axis() -> impl Strategy<Value = Vector3<f64>> {
    (-1.0..1.0f64, 0.0..(2.0 * PI)).prop_map(|(z, phi)| {
        let rho = (1.0 - z * z).sqrt();
        Vector3::new(rho * phi.cos(), rho * phi.sin(), z)
    })
}

/// Three coordinates, each uniform in `range` (rotation vectors in radians, translations in
/// metres).
pub fn vector3(range: std::ops::Range<f64>) -> impl Strategy<Value = [f64; 3]> {
    proptest::array::uniform3(range)
}
