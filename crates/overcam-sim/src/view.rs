//! Marker poses for test sweeps: "a marker at this pixel, this far away, tilted so much".

use super::error::{non_negative, positive, SimError};
use nalgebra::{Matrix3, Point2, Rotation3, Unit, Vector2, Vector3};
use overcam::camera::fisheye::ray_from_pixel;
use overcam::camera::{undistort_point, CameraModel, UndistortMode};
use overcam::pose::Se3;

/// What a tilt of 0 means.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum TiltReference {
    /// The marker faces the camera centre: its normal is the viewing ray (foreshortening
    /// depends on the tilt only).
    #[default]
    ViewingRay,
    /// The marker is parallel to the image plane (a floor marker under an overhead camera).
    OpticalAxis,
}

/// A marker pose described the way tests sweep it.
///
/// The pose is `R = R_face · R_tilt · R_roll`: `R_roll` turns the marker about its own normal
/// by `roll_deg` (counter-clockwise as the camera sees it), `R_tilt` tips it by `tilt_deg`
/// about the in-plane axis at `tilt_axis_deg` from the marker's x axis, and `R_face` makes
/// tilt 0 face the camera as [`TiltReference`] says, marker x along the image's x and marker
/// y up in the image.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct View {
    /// Distance from the camera centre to the marker centre along the viewing ray, metres.
    pub distance_m: f64,
    /// Tilt away from facing, degrees (0 to below 90).
    pub tilt_deg: f64,
    /// Direction of the tilt axis in the marker plane, degrees from the marker's x axis (0:
    /// the top edge comes towards or goes away from the camera).
    pub tilt_axis_deg: f64,
    /// In-plane rotation, degrees, counter-clockwise in the image.
    pub roll_deg: f64,
    /// Where the marker centre appears, pixels (through the camera's distortion).
    pub pixel: Point2<f64>,
    /// What tilt 0 means.
    pub reference: TiltReference,
}

impl View {
    /// A marker facing the camera at `distance_m`, its centre at `pixel`.
    pub fn facing(distance_m: f64, pixel: Point2<f64>) -> Self {
        Self {
            distance_m,
            tilt_deg: 0.0,
            tilt_axis_deg: 0.0,
            roll_deg: 0.0,
            pixel,
            reference: TiltReference::ViewingRay,
        }
    }

    /// This view tilted by `tilt_deg` about the axis at `axis_deg`.
    pub fn tilted(mut self, tilt_deg: f64, axis_deg: f64) -> Self {
        self.tilt_deg = tilt_deg;
        self.tilt_axis_deg = axis_deg;
        self
    }

    /// This view rolled by `roll_deg` about the marker normal.
    pub fn rolled(mut self, roll_deg: f64) -> Self {
        self.roll_deg = roll_deg;
        self
    }

    /// `T_cam_marker` of this view through `camera`.
    ///
    /// # Errors
    /// [`SimError::BadParameter`] for a non-positive distance, a tilt outside `[0, 90)` or
    /// non-finite angles; [`SimError::Camera`] when `pixel` cannot be undistorted (a fisheye
    /// camera's pixel beyond its field).
    #[allow(non_snake_case)]
    pub fn pose(&self, camera: &CameraModel) -> Result<Se3, SimError> {
        positive("view distance_m", self.distance_m)?;
        non_negative("view tilt_deg", self.tilt_deg)?;
        if self.tilt_deg >= 90.0 {
            return Err(SimError::BadParameter {
                name: "view tilt_deg",
                value: self.tilt_deg,
                requirement: "below 90 (the marker would be seen edge-on or from behind)",
            });
        }
        for (name, v) in [
            ("view tilt_axis_deg", self.tilt_axis_deg),
            ("view roll_deg", self.roll_deg),
        ] {
            if !v.is_finite() {
                return Err(SimError::BadParameter {
                    name,
                    value: v,
                    requirement: "finite",
                });
            }
        }
        let pixel = Vector2::new(self.pixel.x, self.pixel.y);
        // A fisheye pixel can look past 90° from the axis, where no pinhole coordinate exists.
        let ray = if camera.distortion.is_fisheye() {
            ray_from_pixel(camera, pixel)?
        } else {
            let solved = undistort_point(camera, pixel, UndistortMode::accurate())?;
            if !solved.converged {
                return Err(SimError::BadParameter {
                    name: "view pixel (the lens model cannot be inverted there)",
                    value: solved.residual_px,
                    requirement: "a pixel the distortion maps a ray to",
                });
            }
            Vector3::new(solved.normalized.x, solved.normalized.y, 1.0).normalize()
        };
        let z = match self.reference {
            TiltReference::ViewingRay => -ray,
            TiltReference::OpticalAxis => Vector3::new(0.0, 0.0, -1.0),
        };
        // Marker x: the camera's x made orthogonal to the normal. A fisheye ray can lie along
        // the camera's ±x (90° to the side); marker x is then the limit of nearby rays,
        // ∓ the camera's z, so that marker y stays up in the image.
        let cam_x = Vector3::x();
        let along = cam_x - z * z.dot(&cam_x);
        let x = if along.norm() > 1e-9 {
            along.normalize()
        } else {
            Vector3::new(0.0, 0.0, -ray.x.signum())
        };
        let y = z.cross(&x);
        let face = Matrix3::from_columns(&[x, y, z]);
        let axis = Unit::new_normalize(Vector3::new(
            self.tilt_axis_deg.to_radians().cos(),
            self.tilt_axis_deg.to_radians().sin(),
            0.0,
        ));
        let tilt = Rotation3::from_axis_angle(&axis, self.tilt_deg.to_radians());
        let roll = Rotation3::from_axis_angle(&Vector3::z_axis(), self.roll_deg.to_radians());
        let r = Rotation3::from_matrix_unchecked(face) * tilt * roll;
        let r = Rotation3::from_matrix(r.matrix());
        Ok(Se3::new(r, ray * self.distance_m)?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use overcam::camera::{project_points, Distortion, Intrinsics};

    fn camera() -> CameraModel {
        let k = Intrinsics::new(900.0, 900.0, 640.0, 360.0, 0.0).unwrap();
        let d = Distortion::from_coeffs(&[-0.25, 0.08, 0.001, -0.0005, 0.0]).unwrap();
        CameraModel::new(k, d).unwrap()
    }

    #[test]
    fn centre_projects_onto_the_requested_pixel() -> Result<(), SimError> {
        let cam = camera();
        for (px, tilt, roll) in [((640.0, 360.0), 0.0, 0.0), ((100.0, 650.0), 60.0, 33.0)] {
            let view = View::facing(1.3, Point2::new(px.0, px.1))
                .tilted(tilt, 20.0)
                .rolled(roll);
            let t = view.pose(&cam)?;
            assert!((t.translation().norm() - 1.3).abs() < 1e-12);
            let (rvec, tvec) = t.to_rvec_tvec();
            let p = project_points(&cam, &rvec, &tvec, &[Vector3::zeros()])?;
            assert!(
                (p[0].x - px.0).abs() < 1e-7 && (p[0].y - px.1).abs() < 1e-7,
                "{p:?}"
            );
        }
        Ok(())
    }

    #[test]
    fn facing_view_at_the_centre_is_opencvs_fronto_parallel_pose() -> Result<(), SimError> {
        let cam = camera();
        let t = View::facing(2.0, Point2::new(640.0, 360.0)).pose(&cam)?;
        let expected = Matrix3::from_diagonal(&Vector3::new(1.0, -1.0, -1.0));
        assert!((t.rotation_matrix() - expected).abs().max() < 1e-9);
        Ok(())
    }

    #[test]
    fn tilt_is_the_angle_between_normal_and_ray() -> Result<(), SimError> {
        let cam = camera();
        let view = View::facing(1.0, Point2::new(300.0, 200.0))
            .tilted(45.0, 70.0)
            .rolled(10.0);
        let t = view.pose(&cam)?;
        let normal = t.rotation_matrix().column(2).into_owned();
        let to_camera = -t.translation().normalize();
        let angle = normal.dot(&to_camera).acos().to_degrees();
        assert!((angle - 45.0).abs() < 1e-9, "{angle}");
        Ok(())
    }

    /// Through a fisheye, a pixel seeing past 90° from the axis (and one seeing exactly along
    /// the camera's ±x) gets a pose whose centre projects back onto it, tilted as asked.
    #[test]
    fn fisheye_views_reach_past_ninety_degrees() -> Result<(), SimError> {
        let cam = CameraModel::new(
            Intrinsics::new(286.0, 286.0, 424.0, 400.0, 0.0)?,
            Distortion::fisheye([-0.0045, 0.038, -0.036, 0.0061])?,
        )?;
        let along_x = |sign: f64| -> Result<Point2<f64>, SimError> {
            let p = project_points(
                &cam,
                &Vector3::zeros(),
                &Vector3::zeros(),
                &[Vector3::new(sign, 0.0, 0.0)],
            )?;
            Ok(Point2::new(p[0].x, p[0].y))
        };
        for pixel in [Point2::new(840.0, 700.0), along_x(1.0)?, along_x(-1.0)?] {
            let t = View::facing(0.7, pixel)
                .tilted(40.0, 25.0)
                .rolled(-15.0)
                .pose(&cam)?;
            let (rvec, tvec) = t.to_rvec_tvec();
            let p = project_points(&cam, &rvec, &tvec, &[Vector3::zeros()])?;
            assert!(
                (p[0].x - pixel.x).abs() < 1e-7 && (p[0].y - pixel.y).abs() < 1e-7,
                "{p:?} vs {pixel:?}"
            );
            let normal = t.rotation_matrix().column(2).into_owned();
            let angle = normal
                .dot(&-t.translation().normalize())
                .acos()
                .to_degrees();
            assert!((angle - 40.0).abs() < 1e-9, "{angle}");
        }
        let ray = View::facing(1.0, Point2::new(840.0, 700.0))
            .pose(&cam)?
            .translation()
            .normalize();
        assert!(
            ray.z < 0.0,
            "the corner pixel looks behind the camera plane: {ray:?}"
        );
        Ok(())
    }

    #[test]
    fn tilt_of_ninety_is_rejected() {
        let err = View::facing(1.0, Point2::new(1.0, 1.0))
            .tilted(90.0, 0.0)
            .pose(&camera())
            .unwrap_err();
        assert!(err.to_string().contains("tilt_deg"), "{err}");
    }
}
