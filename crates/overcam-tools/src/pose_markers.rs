//! The synthetic marker set of the pose benchmarks, shared by `bench_pose` and `bench_peers`
//! (`benches/opencv_pose.py` builds the same set in Python): a 1080p webcam with k1 = −0.30,
//! 1000 markers of side 10 cm at 0.5-2.5 m, tilted up to 50°, spread over the image.

use nalgebra::{Vector2, Vector3};
use overcam::camera::{project_points, CameraModel, Distortion, Intrinsics};
use overcam::pose::marker_object_points;

/// Marker side, metres.
pub const SIDE_M: f64 = 0.1;

/// The camera of the pose benchmarks.
pub fn camera() -> CameraModel {
    CameraModel::new(
        Intrinsics::new(1400.0, 1395.0, 962.0, 541.0, 0.0).expect("valid intrinsics"),
        Distortion::from_coeffs(&[-0.30, 0.11, 0.0008, -0.0005, -0.02]).expect("valid distortion"),
    )
    .expect("valid camera")
}

/// One synthetic marker.
pub struct Marker {
    /// Corners, pixels, in OpenCV's order.
    pub corners: Vec<Vector2<f64>>,
    /// True rotation vector (object → camera).
    pub rvec: Vector3<f64>,
    /// True translation, metres.
    pub tvec: Vector3<f64>,
}

/// The 1000 markers.
pub fn markers(model: &CameraModel) -> Vec<Marker> {
    let obj = marker_object_points(SIDE_M).expect("positive side");
    let mut out = Vec::new();
    let mut k = 0u32;
    while out.len() < 1000 {
        k += 1;
        let f = |a: u32, m: f64| ((k.wrapping_mul(a) % 1000) as f64 / 1000.0) * m;
        let depth = 0.5 + f(7919, 2.0);
        let tvec = Vector3::new(
            (f(104_729, 1.6) - 0.8) * depth,
            (f(1299, 0.9) - 0.45) * depth,
            depth,
        );
        let tilt = f(31, 0.87);
        let rvec = Vector3::new(std::f64::consts::PI + tilt * 0.6, tilt * 0.8, f(17, 0.5));
        if let Ok(px) = project_points(model, &rvec, &tvec, &obj) {
            if px
                .iter()
                .all(|p| p.x > 0.0 && p.x < 1919.0 && p.y > 0.0 && p.y < 1079.0)
            {
                out.push(Marker {
                    corners: px,
                    rvec,
                    tvec,
                });
            }
        }
    }
    out
}
