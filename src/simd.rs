//! Which vector instructions the kernels use: the CPU level, detected once, and the macro that
//! compiles a kernel twice (portable, and for AVX2 + FMA) and picks the copy at run time.
//!
//! Every vector path of the library (and of the simulator's renderer) computes the same
//! values as its portable twin, so the level changes speed, never results; the one exception
//! is the undistortion maps' AVX2 + FMA kernels, which fuse operations as OpenCV's AVX2 build
//! does (`camera::map`).
//!
//! The levels follow the x86-64 micro-architecture levels (psABI) by the features the kernels
//! test: [`CpuLevel::Ssse3Popcnt`] is part of x86-64-v2, [`CpuLevel::Avx2Fma`] part of
//! x86-64-v3. Every other architecture is [`CpuLevel::Scalar`].

/// The vector instructions the running CPU offers the kernels, lowest first: each level has
/// the instructions of the ones below.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum CpuLevel {
    /// Portable code only (SSE2 on x86-64, which every x86-64 CPU has).
    Scalar,
    /// SSSE3 byte shuffles (the fixed-point remap) and POPCNT (the marker cell counts).
    Ssse3Popcnt,
    /// AVX2 and FMA as well: the AVX2 twins (`twin!`), the explicit AVX2 kernels and the
    /// fused undistortion maps.
    Avx2Fma,
}

/// The running CPU's level, detected on the first call and cached.
#[inline]
pub fn level() -> CpuLevel {
    #[cfg(target_arch = "x86_64")]
    {
        static LEVEL: std::sync::OnceLock<CpuLevel> = std::sync::OnceLock::new();
        *LEVEL.get_or_init(detect)
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        CpuLevel::Scalar
    }
}

/// The highest level whose every feature the CPU reports.
#[cfg(target_arch = "x86_64")]
fn detect() -> CpuLevel {
    use std::arch::is_x86_feature_detected as has;
    let v2 = has!("ssse3") && has!("popcnt");
    if v2 && has!("avx2") && has!("fma") {
        CpuLevel::Avx2Fma
    } else if v2 {
        CpuLevel::Ssse3Popcnt
    } else {
        CpuLevel::Scalar
    }
}

/// Whether the CPU is an Intel one with AVX-512F: the CPUs on which the OpenBLAS of OpenCV's
/// pip wheel picks its SkylakeX kernels (`aruco::refine::opencv_blas_block` mimics their
/// summation order). No kernel of the library uses AVX-512.
pub fn intel_with_avx512f() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        static INTEL_512: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
        *INTEL_512.get_or_init(|| {
            // CPUID leaf 0: the vendor string, "GenuineIntel" in EBX, EDX, ECX.
            // (Safe to call in newer Rust; the block is for the oldest compiler of
            // rust-version.)
            #[allow(unused_unsafe)]
            // SAFETY: CPUID exists on every x86-64 CPU, and leaf 0 is always valid.
            let id = unsafe { std::arch::x86_64::__cpuid(0) };
            let intel = (id.ebx, id.edx, id.ecx) == (0x756e_6547, 0x4965_6e69, 0x6c65_746e);
            intel && std::arch::is_x86_feature_detected!("avx512f")
        })
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// Defines a safe function that runs `body` compiled for a [`CpuLevel`]'s instructions when
/// the CPU has them, else `body` as it is: the same code compiled twice, picked at run time.
///
/// ```text
/// overcam::simd::twin! {
///     /// [`band_fast`] for the CPU.
///     fn band[L: Lane](job: &Band<'_>, out: &mut [u8], acc: &mut [L]) {
///         band_fast(job, out, acc)
///     }
/// }
/// ```
///
/// - The copies are AVX2 + FMA ([`CpuLevel::Avx2Fma`]); `Ssse3Popcnt =>` before the function
///   makes them SSSE3 + POPCNT ([`CpuLevel::Ssse3Popcnt`]).
/// - Generic parameters go in square brackets after the name; the parameters are
///   `name: Type` (no patterns).
/// - `body` is emitted twice, so it should be short: typically the call of an
///   `#[inline(always)]` function, which is then compiled into each copy with its
///   instructions. It sees only the parameters (each copy is a function of its own).
/// - `where const NAME` before the body declares a `bool` constant, `true` in the vector copy
///   and `false` in the portable one, for a body that selects explicit vector code.
///
/// Only instruction selection differs between the copies (Rust never contracts `a * b + c`
/// into a fused multiply-add by itself), so both compute the same values.
#[doc(hidden)]
#[macro_export]
macro_rules! __simd_twin {
    (Ssse3Popcnt => $($item:tt)*) => {
        $crate::__simd_twin!(@twin "ssse3,popcnt", Ssse3Popcnt; $($item)*);
    };
    (@twin $features:literal, $level:ident;
        $(#[$meta:meta])*
        $vis:vis fn $name:ident $([$($generics:tt)*])?
            ($($arg:ident : $ty:ty),* $(,)?) $(-> $ret:ty)?
            $(where const $flag:ident)?
            $body:block
    ) => {
        $(#[$meta])*
        #[inline]
        $vis fn $name $(<$($generics)*>)? ($($arg: $ty),*) $(-> $ret)? {
            #[cfg(target_arch = "x86_64")]
            {
                /// `body` compiled with the level's instructions.
                ///
                /// # Safety
                /// The CPU must have them.
                #[target_feature(enable = $features)]
                unsafe fn vector $(<$($generics)*>)? ($($arg: $ty),*) $(-> $ret)? {
                    $(#[allow(dead_code)] const $flag: bool = true;)?
                    $body
                }
                if $crate::simd::level() >= $crate::simd::CpuLevel::$level {
                    // SAFETY: the running CPU has the level's instructions (checked just
                    // above), the only requirement of `vector`.
                    return unsafe { vector($($arg),*) };
                }
            }
            $(#[allow(dead_code)] const $flag: bool = false;)?
            $body
        }
    };
    ($($item:tt)*) => {
        $crate::__simd_twin!(@twin "avx2,fma", Avx2Fma; $($item)*);
    };
}

pub use crate::__simd_twin as twin;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn levels_are_ordered_and_detection_is_stable() {
        assert!(CpuLevel::Scalar < CpuLevel::Ssse3Popcnt);
        assert!(CpuLevel::Ssse3Popcnt < CpuLevel::Avx2Fma);
        assert_eq!(level(), level());
        #[cfg(not(target_arch = "x86_64"))]
        assert_eq!(level(), CpuLevel::Scalar);
    }

    #[cfg(target_arch = "x86_64")]
    #[test]
    fn the_level_matches_the_features() {
        use std::arch::is_x86_feature_detected as has;
        let l = level();
        assert_eq!(l >= CpuLevel::Ssse3Popcnt, has!("ssse3") && has!("popcnt"));
        assert_eq!(
            l == CpuLevel::Avx2Fma,
            has!("ssse3") && has!("popcnt") && has!("avx2") && has!("fma")
        );
    }

    fn sum_body(v: &[f64]) -> f64 {
        v.iter().sum()
    }

    twin! {
        /// Both copies of a plain body.
        fn sum(v: &[f64]) -> f64 {
            sum_body(v)
        }
    }

    twin! {
        Ssse3Popcnt =>
        /// A generic body at the lower level.
        fn ones[T: Copy + Into<u64>](v: &[T]) -> u32 {
            v.iter().map(|&x| x.into().count_ones()).sum()
        }
    }

    twin! {
        /// Which copy ran.
        fn vector_copy() -> bool where const VECTOR {
            VECTOR
        }
    }

    #[test]
    fn twins_compute_their_bodies() {
        let v: Vec<f64> = (0..100).map(|i| f64::from(i) * 0.1).collect();
        assert_eq!(sum(&v).to_bits(), sum_body(&v).to_bits());
        assert_eq!(ones(&[3u8, 255, 0]), 10);
        assert_eq!(vector_copy(), level() >= CpuLevel::Avx2Fma);
    }
}
