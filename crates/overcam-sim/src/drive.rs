//! Differential-drive kinematics with odometry errors: what the robot's wheel odometry
//! believes against where the robot really goes.
//!
//! # The model
//! The controller commands body velocities (v, ω). The motors turn the wheels (treads) so
//! that, with the *nominal* geometry, the right and left treads travel
//! `s_R = (v + ω·b/2)·dt` and `s_L = (v − ω·b/2)·dt` (b: nominal wheelbase). The encoders
//! measure exactly that nominal travel, and the odometry integrates it with the nominal
//! geometry, in the odometry frame that starts at (0, 0, 0).
//!
//! The truth integrates what the treads really do, from the world start pose:
//!
//! - **Systematic errors** (J. Borenstein, L. Feng, "Measurement and correction of
//!   systematic odometry errors in mobile robots", IEEE Trans. Robotics and Automation
//!   12(6), 1996): the diameter ratio `E_d = D_R/D_L`, a scale error of the mean diameter
//!   `E_s = D_mean/D_nominal`, and the wheelbase error `E_b = b_actual/b_nominal`. A wheel
//!   travels its encoder reading times its actual diameter over the nominal one:
//!   `a_R = s_R·E_s·2E_d/(E_d + 1)`, `a_L = s_L·E_s·2/(E_d + 1)`, and the body turns by
//!   `(a_R − a_L)/(E_b·b)`.
//! - **Random slip** (non-systematic errors): each tread's travel gets a zero-mean Gaussian
//!   error whose variance grows linearly with the distance that tread travelled,
//!   `σ² = k·|s|` (K. S. Chong, L. Kleeman, "Accurate odometry and error modelling for a
//!   mobile robot", ICRA 1997), and the heading gets an extra zero-mean Gaussian error of
//!   variance `k_θ·|ω·dt|` per radian turned, for the lateral skid of tracked or skid-steered
//!   treads when they turn.
//!
//! Each step is integrated exactly as a circular arc (constant v and ω over the step), for
//! both the odometry and the truth, so an ideal model reproduces the kinematics to rounding
//! whatever the step. The random part is drawn once per step from [`SimRng`], so a seed
//! gives the same trajectory on every platform; with both variances zero the seed does not
//! matter at all.
//!
//! # The Cozmo parameters ([`DriveModel::cozmo`])
//! - Nominal wheelbase 47.7 mm: Anki's firmware value for the distance between the centres
//!   of Cozmo's front treads (its SDK quotes "about 46 mm").
//! - `E_d = 1.002`: the diameter ratios Borenstein and Feng correct on their wheeled test
//!   robots are of the order of 10⁻³ away from 1; a tread's effective rolling diameter also depends on its
//!   tension and sag, so we take 0.2 %. On a 47.7 mm base that curves a nominally straight
//!   path by `2(E_d − 1)/((E_d + 1)·E_b·b)` ≈ 2.4° per metre (to the left).
//! - `E_b = 1.008`: Borenstein and Feng find the wheelbase the less certain parameter (a wide
//!   wheel has no single point of contact), with errors of the order of a percent. Treads are
//!   worse: a skid-steered tread contacts the floor along its whole length and turning drags
//!   it sideways, so the effective wheelbase is larger than the tread separation and changes
//!   with the floor and the load. Anki's odometry is tuned to an effective value; we model
//!   the residual on this floor as 0.8 %, which under-turns the 900° spin by
//!   900°·(1 − 1/E_b) ≈ 7.1°. (2-4 % would under-turn it by 18-35° and end the return
//!   0.2-0.5 m off, far beyond the several degrees a tuned robot shows.) Both orders of
//!   magnitude are our reading of the paper; its per-robot tables were not re-checked for
//!   this choice, which is a documented assumption, not a measurement of a Cozmo.
//! - `E_s = 1.0`: a mean-diameter scale error only stretches the course along the corridor
//!   and is calibrated away by anyone who measures one straight run; kept as a parameter.
//! - `k = 1e-7 m²/m` per tread (σ ≈ 0.3 mm per metre of tread travel) and
//!   `k_θ = 3e-5 rad²/rad`: together about 1.5° (1σ) of random heading error over the 900°
//!   spin and 2 m of straight driving.
//!
//! Over the brief's scenario (1 m straight at 80 mm/s, 900° in place at 1.5 rad/s counted by
//! odometry, 1 m back), the systematic part alone ends 83 mm from the start, 4.8° off after
//! the spin and 2.4° off at the end; with the random part over 20 seeds the median (max)
//! errors are 85 (133) mm, 5.1° (7.9°) after the spin and 2.9° (5.1°) at the end (test
//! `cozmo_drifts_by_centimetres_and_degrees_over_the_course`).

use super::error::{non_negative, positive};
use super::{SimError, SimRng};
use overcam::localize::odometry::wrap_angle;
use overcam::localize::Pose2;

/// The drive's geometry and error parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DriveModel {
    /// Wheelbase (tread separation) the odometry assumes, metres.
    pub wheelbase_m: f64,
    /// Borenstein and Feng's `E_d`: right over left wheel (tread) diameter, 1 for none.
    pub diameter_ratio: f64,
    /// Borenstein and Feng's `E_b`: actual (effective) over nominal wheelbase, 1 for none.
    pub wheelbase_ratio: f64,
    /// Mean actual wheel diameter over the nominal one (distance scale error), 1 for none.
    pub diameter_scale: f64,
    /// Variance of each tread's travel error per metre that tread travels, m²/m
    /// (Chong and Kleeman's `k`).
    pub slip_var_m2_per_m: f64,
    /// Extra heading variance per radian turned (skid of the treads), rad²/rad.
    pub turn_var_rad2_per_rad: f64,
}

impl DriveModel {
    /// A drive without any error (odometry equals truth up to the start pose).
    pub fn ideal(wheelbase_m: f64) -> Self {
        Self {
            wheelbase_m,
            diameter_ratio: 1.0,
            wheelbase_ratio: 1.0,
            diameter_scale: 1.0,
            slip_var_m2_per_m: 0.0,
            turn_var_rad2_per_rad: 0.0,
        }
    }

    /// A Cozmo-sized tread drive with realistic systematic and random errors (the choice is
    /// explained in the module doc).
    pub fn cozmo() -> Self {
        Self {
            wheelbase_m: 0.0477,
            diameter_ratio: 1.002,
            wheelbase_ratio: 1.008,
            diameter_scale: 1.0,
            slip_var_m2_per_m: 1e-7,
            turn_var_rad2_per_rad: 3e-5,
        }
    }

    /// The same model without its random part (systematic errors only).
    pub fn without_slip(self) -> Self {
        Self {
            slip_var_m2_per_m: 0.0,
            turn_var_rad2_per_rad: 0.0,
            ..self
        }
    }

    /// Checks every parameter.
    ///
    /// # Errors
    /// [`SimError::BadParameter`] naming the parameter.
    pub fn validate(&self) -> Result<(), SimError> {
        positive("wheelbase_m", self.wheelbase_m)?;
        for (name, value) in [
            ("diameter_ratio", self.diameter_ratio),
            ("wheelbase_ratio", self.wheelbase_ratio),
            ("diameter_scale", self.diameter_scale),
        ] {
            if !(value.is_finite() && (0.5..=2.0).contains(&value)) {
                return Err(SimError::BadParameter {
                    name,
                    value,
                    requirement: "a ratio in [0.5, 2]",
                });
            }
        }
        non_negative("slip_var_m2_per_m", self.slip_var_m2_per_m)?;
        non_negative("turn_var_rad2_per_rad", self.turn_var_rad2_per_rad)?;
        Ok(())
    }

    /// Actual travel of the right and left treads per metre of nominal (encoder) travel.
    fn travel_factors(&self) -> (f64, f64) {
        let e = self.diameter_ratio;
        let s = self.diameter_scale;
        (s * 2.0 * e / (e + 1.0), s * 2.0 / (e + 1.0))
    }
}

/// Moves `p` along a circular arc of length `d` (metres) that turns by `dtheta` (radians):
/// the chord has length `d·sinc(dθ/2)` and points along the mid-arc heading.
fn advance(p: &mut Pose2, d: f64, dtheta: f64) {
    let half = 0.5 * dtheta;
    let sinc = if half.abs() < 1e-4 {
        1.0 - half * half / 6.0
    } else {
        half.sin() / half
    };
    let chord = d * sinc;
    let mid = p.yaw + half;
    p.x += chord * mid.cos();
    p.y += chord * mid.sin();
    p.yaw = wrap_angle(p.yaw + dtheta);
}

/// A simulated robot: its true world pose and its odometry pose, driven by commanded body
/// velocities.
#[derive(Debug, Clone)]
pub struct DiffDrive {
    model: DriveModel,
    truth: Pose2,
    odom: Pose2,
    truth_turned: f64,
    odom_turned: f64,
    rng: SimRng,
}

impl DiffDrive {
    /// A robot at `start` (world frame) whose odometry frame starts at (0, 0, 0) there;
    /// `seed` drives the random slip.
    ///
    /// # Errors
    /// An invalid model or a non-finite start pose.
    pub fn new(model: DriveModel, start: Pose2, seed: u64) -> Result<Self, SimError> {
        model.validate()?;
        finite("start.x", start.x)?;
        finite("start.y", start.y)?;
        finite("start.yaw", start.yaw)?;
        Ok(Self {
            model,
            truth: Pose2::new(start.x, start.y, wrap_angle(start.yaw)),
            odom: Pose2::default(),
            truth_turned: 0.0,
            odom_turned: 0.0,
            rng: SimRng::new(seed),
        })
    }

    /// Drives `dt_s` seconds at the commanded forward speed `v_mps` (metres per second) and
    /// turn rate `omega_radps` (radians per second, counter-clockwise positive).
    ///
    /// # Errors
    /// A non-finite command or a non-positive `dt_s`.
    pub fn step(&mut self, v_mps: f64, omega_radps: f64, dt_s: f64) -> Result<(), SimError> {
        finite("v_mps", v_mps)?;
        finite("omega_radps", omega_radps)?;
        positive("dt_s", dt_s)?;
        let m = &self.model;
        let b = m.wheelbase_m;
        // Encoder (nominal) travel of each tread.
        let s_r = (v_mps + 0.5 * omega_radps * b) * dt_s;
        let s_l = (v_mps - 0.5 * omega_radps * b) * dt_s;
        // Odometry: nominal geometry.
        let odom_turn = (s_r - s_l) / b;
        advance(&mut self.odom, 0.5 * (s_r + s_l), odom_turn);
        self.odom_turned += odom_turn;
        // Truth: actual diameters, slip, effective wheelbase, skid.
        let (f_r, f_l) = m.travel_factors();
        let (g_r, g_l) = self.rng.gaussian_pair();
        let g_turn = self.rng.gaussian();
        let a_r = s_r * f_r + (m.slip_var_m2_per_m * s_r.abs()).sqrt() * g_r;
        let a_l = s_l * f_l + (m.slip_var_m2_per_m * s_l.abs()).sqrt() * g_l;
        let turn = (a_r - a_l) / (m.wheelbase_ratio * b)
            + (m.turn_var_rad2_per_rad * odom_turn.abs()).sqrt() * g_turn;
        advance(&mut self.truth, 0.5 * (a_r + a_l), turn);
        self.truth_turned += turn;
        if !(self.truth.x.is_finite() && self.truth.y.is_finite() && self.odom.x.is_finite()) {
            return Err(SimError::BadParameter {
                name: "v_mps",
                value: v_mps,
                requirement: "small enough that the poses stay finite",
            });
        }
        Ok(())
    }

    /// The true pose, world frame (metres, radians).
    pub fn truth(&self) -> Pose2 {
        self.truth
    }

    /// The odometry pose, odometry frame (metres, radians).
    pub fn odometry(&self) -> Pose2 {
        self.odom
    }

    /// Total (unwrapped) true rotation since the start, radians, counter-clockwise positive.
    pub fn truth_turned_rad(&self) -> f64 {
        self.truth_turned
    }

    /// Total (unwrapped) rotation the odometry has counted since the start, radians.
    pub fn odometry_turned_rad(&self) -> f64 {
        self.odom_turned
    }

    /// The model.
    pub fn model(&self) -> &DriveModel {
        &self.model
    }
}

fn finite(name: &'static str, value: f64) -> Result<(), SimError> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(SimError::BadParameter {
            name,
            value,
            requirement: "finite",
        })
    }
}

#[cfg(test)]
mod tests {
    //! Tolerances:
    //! - `EXACT`: 1e-9 (metres or radians) for closed forms computed in another way; the arc
    //!   integration is exact, so only rounding over a few thousand steps remains.
    //! - `VAR_REL`: 0.12 relative error of a variance estimated from `SEEDS` = 2000 runs (the
    //!   standard error of a Gaussian variance estimate is √(2/n) ≈ 3.2 %, so this is almost
    //!   4σ).
    use super::*;
    use proptest::prelude::*;
    use std::f64::consts::{PI, TAU};

    const EXACT: f64 = 1e-9;
    const VAR_REL: f64 = 0.12;
    const SEEDS: u64 = 2000;

    fn run(model: DriveModel, start: Pose2, seed: u64, steps: &[(f64, f64, f64)]) -> DiffDrive {
        let mut d = DiffDrive::new(model, start, seed).unwrap();
        for &(v, w, dt) in steps {
            d.step(v, w, dt).unwrap();
        }
        d
    }

    #[test]
    fn ideal_model_follows_the_exact_arc() {
        // 200 steps of 0.01 s at v = 0.1 m/s, ω = 0.5 rad/s: an arc of radius 0.2 m turning
        // by 1 rad, from the start pose (0.3, −0.2, 0.4).
        let start = Pose2::new(0.3, -0.2, 0.4);
        let d = run(
            DriveModel::ideal(0.05),
            start,
            1,
            &vec![(0.1, 0.5, 0.01); 200],
        );
        let (r, phi) = (0.2, 1.0);
        let cx = start.x - r * start.yaw.sin();
        let cy = start.y + r * start.yaw.cos();
        let end = start.yaw + phi;
        let expect = Pose2::new(cx + r * end.sin(), cy - r * end.cos(), end);
        let t = d.truth();
        assert!((t.x - expect.x).abs() < EXACT && (t.y - expect.y).abs() < EXACT);
        assert!(
            wrap_angle(t.yaw - expect.yaw).abs() < EXACT,
            "{t:?} {expect:?}"
        );
        // Odometry: the same arc from the origin.
        let o = d.odometry();
        let expect_o = Pose2::new(r * phi.sin(), r * (1.0 - phi.cos()), phi);
        assert!((o.x - expect_o.x).abs() < EXACT && (o.y - expect_o.y).abs() < EXACT);
        assert!((o.yaw - expect_o.yaw).abs() < EXACT, "{o:?} {expect_o:?}");
    }

    #[test]
    fn turning_in_place_with_a_wider_effective_wheelbase_under_turns_by_e_b() {
        let e_b = 1.03;
        let model = DriveModel {
            wheelbase_ratio: e_b,
            ..DriveModel::ideal(0.047)
        };
        // Nominal 2π: 1000 steps of 2π/1000 rad.
        let d = run(model, Pose2::default(), 3, &vec![(0.0, TAU, 0.001); 1000]);
        assert!((d.odometry_turned_rad() - TAU).abs() < EXACT);
        assert!(
            (d.truth_turned_rad() - TAU / e_b).abs() < EXACT,
            "true rotation {} against 2π/E_b = {}",
            d.truth_turned_rad(),
            TAU / e_b
        );
        // In place: the position does not move.
        assert!(d.truth().position().norm() < EXACT);
    }

    #[test]
    fn unequal_diameters_curve_a_straight_drive_by_the_closed_form_angle() {
        let (e_d, e_b, b, len) = (1.01, 1.02, 0.047, 0.5);
        let model = DriveModel {
            diameter_ratio: e_d,
            wheelbase_ratio: e_b,
            ..DriveModel::ideal(b)
        };
        let d = run(model, Pose2::default(), 5, &vec![(0.1, 0.0, 0.01); 500]);
        // Right tread travels 2E_d/(E_d+1)·L, left 2/(E_d+1)·L: mean L, difference
        // 2(E_d−1)/(E_d+1)·L over the effective base E_b·b.
        let phi = 2.0 * (e_d - 1.0) / (e_d + 1.0) * len / (e_b * b);
        let radius = len / phi;
        let t = d.truth();
        assert!((t.yaw - phi).abs() < EXACT, "yaw {} against {phi}", t.yaw);
        assert!((t.x - radius * phi.sin()).abs() < EXACT);
        assert!((t.y - radius * (1.0 - phi.cos())).abs() < EXACT);
        // Odometry believes it went straight.
        let o = d.odometry();
        assert!((o.x - len).abs() < EXACT && o.y.abs() < EXACT && o.yaw.abs() < EXACT);
    }

    #[test]
    fn diameter_scale_stretches_the_distance() {
        let model = DriveModel {
            diameter_scale: 1.02,
            ..DriveModel::ideal(0.047)
        };
        let d = run(model, Pose2::default(), 5, &vec![(0.1, 0.0, 0.01); 100]);
        assert!((d.truth().x - 0.102).abs() < EXACT);
        assert!((d.odometry().x - 0.1).abs() < EXACT);
    }

    /// Variance over `SEEDS` runs of the true heading after `steps`.
    fn heading_variance(model: DriveModel, steps: &[(f64, f64, f64)]) -> f64 {
        let turned: Vec<f64> = (0..SEEDS)
            .map(|s| run(model, Pose2::default(), s, steps).truth_turned_rad())
            .collect();
        let mean = turned.iter().sum::<f64>() / SEEDS as f64;
        turned.iter().map(|t| (t - mean).powi(2)).sum::<f64>() / (SEEDS - 1) as f64
    }

    #[test]
    fn slip_variance_grows_linearly_with_distance() {
        // Straight: the heading is the sum of (n_R − n_L)/b over the steps, so its variance
        // is exactly 2·k·L/b² (independent of the path's shape, no small-angle step).
        let (k, b) = (1e-6, 0.05);
        let model = DriveModel {
            slip_var_m2_per_m: k,
            ..DriveModel::ideal(b)
        };
        for len in [0.2, 0.8] {
            let steps = vec![(0.1, 0.0, 0.05); (len / 0.005_f64).round() as usize];
            let var = heading_variance(model, &steps);
            let expect = 2.0 * k * len / (b * b);
            assert!(
                (var / expect - 1.0).abs() < VAR_REL,
                "L = {len}: variance {var} against 2kL/b² = {expect}"
            );
        }
    }

    #[test]
    fn turning_noise_grows_linearly_with_the_angle() {
        // In place by φ: each tread travels φ·b/2, so the variance is
        // 2·k·(φb/2)/(E_b·b)² + k_θ·φ.
        let (k, kt, b, e_b) = (1e-6, 1e-4, 0.05, 1.02);
        let model = DriveModel {
            slip_var_m2_per_m: k,
            turn_var_rad2_per_rad: kt,
            wheelbase_ratio: e_b,
            ..DriveModel::ideal(b)
        };
        for turns in [1.0, 4.0] {
            let phi = turns * TAU;
            let steps = vec![(0.0, 1.5, 0.04); (phi / 0.06).round() as usize];
            let phi = steps.len() as f64 * 0.06;
            let var = heading_variance(model, &steps);
            let expect = k * phi * b / (e_b * b).powi(2) + kt * phi;
            assert!(
                (var / expect - 1.0).abs() < VAR_REL,
                "{turns} turns: variance {var} against {expect}"
            );
        }
    }

    #[test]
    fn same_seed_same_trajectory_other_seed_differs() {
        let steps: Vec<(f64, f64, f64)> = (0..300)
            .map(|i| (0.08, (i as f64 * 0.1).sin(), 0.02))
            .collect();
        let a = run(DriveModel::cozmo(), Pose2::new(0.1, 0.2, 0.3), 42, &steps);
        let b = run(DriveModel::cozmo(), Pose2::new(0.1, 0.2, 0.3), 42, &steps);
        let c = run(DriveModel::cozmo(), Pose2::new(0.1, 0.2, 0.3), 43, &steps);
        assert_eq!(a.truth(), b.truth());
        assert_eq!(a.odometry(), b.odometry());
        assert_ne!(a.truth(), c.truth());
        // The odometry does not depend on the seed.
        assert_eq!(a.odometry(), c.odometry());
        // Without the random part the seed does not matter.
        let m = DriveModel::cozmo().without_slip();
        let d = run(m, Pose2::default(), 1, &steps);
        let e = run(m, Pose2::default(), 2, &steps);
        assert_eq!(d.truth(), e.truth());
    }

    #[test]
    fn bad_parameters_are_named() {
        let cases: [(&str, DriveModel); 6] = [
            (
                "wheelbase_m",
                DriveModel {
                    wheelbase_m: 0.0,
                    ..DriveModel::cozmo()
                },
            ),
            (
                "diameter_ratio",
                DriveModel {
                    diameter_ratio: f64::NAN,
                    ..DriveModel::cozmo()
                },
            ),
            (
                "wheelbase_ratio",
                DriveModel {
                    wheelbase_ratio: 0.0,
                    ..DriveModel::cozmo()
                },
            ),
            (
                "diameter_scale",
                DriveModel {
                    diameter_scale: 3.0,
                    ..DriveModel::cozmo()
                },
            ),
            (
                "slip_var_m2_per_m",
                DriveModel {
                    slip_var_m2_per_m: -1.0,
                    ..DriveModel::cozmo()
                },
            ),
            (
                "turn_var_rad2_per_rad",
                DriveModel {
                    turn_var_rad2_per_rad: f64::INFINITY,
                    ..DriveModel::cozmo()
                },
            ),
        ];
        for (want, model) in cases {
            match DiffDrive::new(model, Pose2::default(), 0) {
                Err(SimError::BadParameter { name, .. }) => assert_eq!(name, want),
                other => panic!("{want}: {other:?}"),
            }
        }
        let mut d = DiffDrive::new(DriveModel::cozmo(), Pose2::default(), 0).unwrap();
        for (v, w, dt, want) in [
            (f64::NAN, 0.0, 0.1, "v_mps"),
            (0.0, f64::INFINITY, 0.1, "omega_radps"),
            (0.0, 0.0, 0.0, "dt_s"),
            (0.0, 0.0, -1.0, "dt_s"),
        ] {
            match d.step(v, w, dt) {
                Err(SimError::BadParameter { name, .. }) => assert_eq!(name, want),
                other => panic!("{want}: {other:?}"),
            }
        }
        assert!(matches!(
            DiffDrive::new(DriveModel::cozmo(), Pose2::new(f64::NAN, 0.0, 0.0), 0),
            Err(SimError::BadParameter {
                name: "start.x",
                ..
            })
        ));
    }

    /// The brief's drift scenario, open loop by odometry: 1 m straight at 80 mm/s, 900° in
    /// place at 1.5 rad/s counted by odometry, 1 m straight. Returns the true pose (the start
    /// is the origin, so odometry and world frames coincide; odometry ends at (0, 0, π)), and
    /// the true heading error right after the spin (radians, against facing back).
    fn out_spin_back(model: DriveModel, seed: u64) -> (Pose2, f64) {
        let dt = 0.02;
        let mut d = DiffDrive::new(model, Pose2::default(), seed).unwrap();
        for _ in 0..625 {
            d.step(0.08, 0.0, dt).unwrap();
        }
        let target = 2.5 * TAU;
        while d.odometry_turned_rad() < target - 1e-12 {
            let w = (target - d.odometry_turned_rad()) / dt;
            d.step(0.0, w.min(1.5), dt).unwrap();
        }
        let after_spin = d.truth_turned_rad() - PI - 2.0 * TAU;
        for _ in 0..625 {
            d.step(0.08, 0.0, dt).unwrap();
        }
        let o = d.odometry();
        assert!(o.position().norm() < 1e-9 && wrap_angle(o.yaw - PI).abs() < 1e-9);
        (d.truth(), after_spin)
    }

    #[test]
    fn cozmo_drifts_by_centimetres_and_degrees_over_the_course() {
        // The brief's target: tens of millimetres and several degrees. Bounds: median final
        // position error within [20, 200] mm, median heading error after the spin within
        // [2°, 15°].
        let mut pos: Vec<f64> = Vec::new();
        let mut spin: Vec<f64> = Vec::new();
        let mut fin: Vec<f64> = Vec::new();
        for seed in 0..20 {
            let (t, after) = out_spin_back(DriveModel::cozmo(), seed);
            pos.push(t.position().norm() * 1e3);
            spin.push(after.abs().to_degrees());
            fin.push(wrap_angle(t.yaw - PI).abs().to_degrees());
        }
        let (sys, sys_after) = out_spin_back(DriveModel::cozmo().without_slip(), 0);
        let median_max = |v: &mut Vec<f64>| {
            v.sort_by(f64::total_cmp);
            (0.5 * (v[9] + v[10]), v[19])
        };
        let (pm, px) = median_max(&mut pos);
        let (sm, sx) = median_max(&mut spin);
        let (fm, fx) = median_max(&mut fin);
        println!(
            "cozmo drift over 20 seeds (median, max): final position {pm:.1}, {px:.1} mm; \
             heading after the spin {sm:.2}, {sx:.2}°; final heading {fm:.2}, {fx:.2}°. \
             Systematic part alone: {:.1} mm, {:.2}° after the spin, {:.2}° final",
            sys.position().norm() * 1e3,
            sys_after.to_degrees(),
            wrap_angle(sys.yaw - PI).to_degrees()
        );
        assert!(
            (20.0..=200.0).contains(&pm),
            "median position error {pm} mm"
        );
        assert!(
            (2.0..=15.0).contains(&sm),
            "median heading error {sm}° after the spin"
        );
    }

    proptest! {
        #![proptest_config(crate::test_seed::config(256))]

        #[test]
        fn step_size_does_not_change_an_ideal_arc(
            v in -0.2..0.2f64, w in -3.0..3.0f64, n in 1usize..50, yaw in -PI..PI,
        ) {
            // One step of n·dt equals n steps of dt (constant command: exact arcs compose).
            let start = Pose2::new(0.1, 0.2, yaw);
            let one = run(DriveModel::ideal(0.047), start, 0, &[(v, w, 0.01 * n as f64)]);
            let many = run(DriveModel::ideal(0.047), start, 0, &vec![(v, w, 0.01); n]);
            let (a, b) = (one.truth(), many.truth());
            prop_assert!((a.x - b.x).abs() < EXACT && (a.y - b.y).abs() < EXACT);
            prop_assert!(wrap_angle(a.yaw - b.yaw).abs() < EXACT);
        }

        #[test]
        fn systematic_errors_compose_exactly_over_steps(
            e_d in 0.98..1.02f64, e_b in 0.95..1.1f64, v in -0.2..0.2f64, w in -3.0..3.0f64,
            n in 1usize..50,
        ) {
            let model = DriveModel {
                diameter_ratio: e_d,
                wheelbase_ratio: e_b,
                ..DriveModel::ideal(0.047)
            };
            let one = run(model, Pose2::default(), 0, &[(v, w, 0.01 * n as f64)]);
            let many = run(model, Pose2::default(), 0, &vec![(v, w, 0.01); n]);
            let (a, b) = (one.truth(), many.truth());
            prop_assert!((a.x - b.x).abs() < EXACT && (a.y - b.y).abs() < EXACT);
            prop_assert!((one.truth_turned_rad() - many.truth_turned_rad()).abs() < EXACT);
        }
    }
}
