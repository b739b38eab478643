//! The robot program of the experiment: a waypoint controller that drives the course from its
//! pose estimate (odometry alone, or odometry corrected by the camera).
//!
//! # The mission
//! [`Phase::Outbound`] legs through the course's outbound waypoints, [`Phase::FaceCube`]
//! (turn in place towards the cube), [`Phase::Lift`] (stand still `lift_s`, then the cube is
//! carried), [`Phase::Spin`] (turn counter-clockwise in place until the *odometry* has
//! counted `spin_turns` full turns: a real robot counts its spin by its wheels),
//! [`Phase::Face`] (turn in place towards the first return waypoint), [`Phase::Return`] legs
//! (the outbound waypoints reversed without the pick-up point, where the robot already
//! stands, then the start), [`Phase::Align`] (turn in place to the start heading), then
//! [`Phase::Done`].
//!
//! # The legs
//! Every update re-plans from the believed pose alone, so a camera correction that makes the
//! believed pose jump changes the next command and nothing else (there is no integrator to
//! wind up). On a leg the robot turns in place when the bearing error to the waypoint exceeds
//! `turn_in_place_rad` (until it is within `heading_tolerance_rad`), otherwise drives at
//! cruise speed (scaled by the cosine of the bearing error) with proportional heading
//! correction, and slows down linearly within `slow_radius_m` of the waypoint. A waypoint is
//! reached within `waypoint_tolerance_m` once it is abeam: inside the tolerance the robot
//! drives straight on at the slowest approach speed until the point is less than 5 % of the
//! tolerance ahead, so it neither stops a tolerance short of every point nor turns for it
//! (a bearing measured over millimetres is mostly noise). Commands never overshoot in one step: the speed is
//! at most the remaining distance over `dt`, the turn rate at most the remaining angle over
//! `dt`. Limits: `|v| ≤ cruise_mps`, `|ω| ≤ turn_radps`.

use super::course::Course;
use super::SimError;
use nalgebra::Point2;
use overcam::localize::odometry::wrap_angle;
use overcam::localize::Pose2;
use std::f64::consts::TAU;

/// Speeds, tolerances and the spin of the mission.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControllerParams {
    /// Forward speed on the straight legs, metres per second.
    pub cruise_mps: f64,
    /// Largest turn rate, radians per second.
    pub turn_radps: f64,
    /// A waypoint counts as reached within this distance, metres.
    pub waypoint_tolerance_m: f64,
    /// Turns in place after lifting the cube (2.5 in the study).
    pub spin_turns: f64,
    /// Time the lift takes, seconds.
    pub lift_s: f64,
    /// A turn in place ends within this heading error, radians.
    pub heading_tolerance_rad: f64,
    /// On a leg, a bearing error above this stops the robot to turn in place, radians.
    pub turn_in_place_rad: f64,
    /// Turn rate per radian of heading error, 1/s (driving and turning in place).
    pub heading_gain_per_s: f64,
    /// Within this distance of a waypoint the speed falls linearly, metres.
    pub slow_radius_m: f64,
    /// The slowest approach speed as a fraction of `cruise_mps`, `(0, 1]`.
    pub min_speed_fraction: f64,
    /// The slowest turn in place as a fraction of `turn_radps`, `(0, 1]` (so that a turn
    /// does not creep towards its target).
    pub min_turn_fraction: f64,
}

impl Default for ControllerParams {
    fn default() -> Self {
        Self {
            cruise_mps: 0.08,
            turn_radps: 1.5,
            waypoint_tolerance_m: 0.01,
            spin_turns: 2.5,
            lift_s: 1.0,
            heading_tolerance_rad: 0.005,
            turn_in_place_rad: 0.25,
            heading_gain_per_s: 3.0,
            slow_radius_m: 0.05,
            min_speed_fraction: 0.25,
            min_turn_fraction: 0.1,
        }
    }
}

impl ControllerParams {
    /// Checks every parameter.
    ///
    /// # Errors
    /// [`SimError::BadParameter`] naming the parameter.
    pub fn validate(&self) -> Result<(), SimError> {
        use super::error::{non_negative, positive};
        positive("cruise_mps", self.cruise_mps)?;
        positive("turn_radps", self.turn_radps)?;
        positive("waypoint_tolerance_m", self.waypoint_tolerance_m)?;
        non_negative("spin_turns", self.spin_turns)?;
        non_negative("lift_s", self.lift_s)?;
        positive("heading_tolerance_rad", self.heading_tolerance_rad)?;
        positive("turn_in_place_rad", self.turn_in_place_rad)?;
        if self.turn_in_place_rad < self.heading_tolerance_rad {
            return Err(SimError::BadParameter {
                name: "turn_in_place_rad",
                value: self.turn_in_place_rad,
                requirement: "at least heading_tolerance_rad",
            });
        }
        positive("heading_gain_per_s", self.heading_gain_per_s)?;
        positive("slow_radius_m", self.slow_radius_m)?;
        for (name, value) in [
            ("min_speed_fraction", self.min_speed_fraction),
            ("min_turn_fraction", self.min_turn_fraction),
        ] {
            if !(value > 0.0 && value <= 1.0) {
                return Err(SimError::BadParameter {
                    name,
                    value,
                    requirement: "in (0, 1]",
                });
            }
        }
        Ok(())
    }
}

/// Where the mission is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Phase {
    /// Driving to outbound waypoint `leg`.
    Outbound {
        /// Index into the course's outbound waypoints.
        leg: usize,
    },
    /// At the pick-up point, turning in place to face the cube.
    FaceCube,
    /// Lifting the cube.
    Lift,
    /// Turning in place `spin_turns` times (counted by odometry).
    Spin,
    /// Turning to face the way back.
    Face,
    /// Driving back to return waypoint `leg` (the outbound points reversed without the
    /// pick-up point, then the start; see [`Controller::return_waypoints`]).
    Return {
        /// Index into the return waypoints.
        leg: usize,
    },
    /// At the start: turning in place to the start heading.
    Align,
    /// At the start: stopped.
    Done,
}

/// Body velocities for the next control step.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Command {
    /// Forward speed, metres per second.
    pub v_mps: f64,
    /// Turn rate, radians per second (counter-clockwise positive).
    pub omega_radps: f64,
}

/// The mission state machine.
#[derive(Debug, Clone)]
pub struct Controller {
    params: ControllerParams,
    phase: Phase,
    carrying: bool,
    outbound: Vec<Point2<f64>>,
    back: Vec<Point2<f64>>,
    cube: Point2<f64>,
    start_yaw: f64,
    /// Turning in place on the current leg (hysteresis between the two heading thresholds).
    rotating: bool,
    /// When the lift began, seconds.
    lift_start_s: Option<f64>,
    /// Odometry yaw of the previous update, radians (to unwrap the odometry heading).
    last_odom_yaw: Option<f64>,
    /// Odometry rotation counted since the spin began, radians.
    spun_rad: f64,
    /// Every phase entered, with the time of the update that entered it.
    history: Vec<(Phase, f64)>,
}

/// The most phase changes one update may make (every phase at most once, plus slack).
const MAX_TRANSITIONS: usize = 8;

impl Controller {
    /// A controller for `course`.
    ///
    /// # Errors
    /// Invalid parameters, a course without waypoints or a non-finite course pose.
    pub fn new(course: &Course, params: ControllerParams) -> Result<Self, SimError> {
        params.validate()?;
        if course.outbound.is_empty() {
            return Err(SimError::BadParameter {
                name: "course.outbound",
                value: 0.0,
                requirement: "at least one waypoint",
            });
        }
        let finite = |name: &'static str, v: f64| {
            if v.is_finite() {
                Ok(())
            } else {
                Err(SimError::BadParameter {
                    name,
                    value: v,
                    requirement: "finite",
                })
            }
        };
        for p in &course.outbound {
            finite("course.outbound", p.x)?;
            finite("course.outbound", p.y)?;
        }
        for (name, v) in [
            ("course.start", course.start.x),
            ("course.start", course.start.y),
            ("course.start", course.start.yaw),
            ("course.cube", course.cube.x),
            ("course.cube", course.cube.y),
        ] {
            finite(name, v)?;
        }
        let n = course.outbound.len();
        let mut back: Vec<Point2<f64>> = course.outbound[..n - 1].iter().rev().copied().collect();
        back.push(Point2::new(course.start.x, course.start.y));
        Ok(Self {
            params,
            phase: Phase::Outbound { leg: 0 },
            carrying: false,
            outbound: course.outbound.clone(),
            back,
            cube: Point2::new(course.cube.x, course.cube.y),
            start_yaw: wrap_angle(course.start.yaw),
            rotating: false,
            lift_start_s: None,
            last_odom_yaw: None,
            spun_rad: 0.0,
            history: vec![(Phase::Outbound { leg: 0 }, 0.0)],
        })
    }

    /// The command for the next `dt_s` seconds, from the believed world pose (`believed`), the
    /// raw odometry pose (`odom`, used to count the spin) and the time `t_s` (seconds).
    ///
    /// Non-finite input or a non-positive `dt_s` gives a stop command and changes nothing.
    pub fn update(&mut self, believed: Pose2, odom: Pose2, t_s: f64, dt_s: f64) -> Command {
        let ok = [believed.x, believed.y, believed.yaw, odom.yaw, t_s, dt_s]
            .iter()
            .all(|v| v.is_finite());
        if !ok || dt_s <= 0.0 {
            return Command::default();
        }
        let odom_step = self
            .last_odom_yaw
            .map_or(0.0, |prev| wrap_angle(odom.yaw - prev));
        self.last_odom_yaw = Some(odom.yaw);
        if self.phase == Phase::Spin {
            self.spun_rad += odom_step;
        }
        let p = self.params;
        for _ in 0..MAX_TRANSITIONS {
            let cmd = match self.phase {
                Phase::Outbound { leg } => self.drive_to(self.outbound[leg], believed, dt_s),
                Phase::FaceCube => self.turn_to_point(self.cube, believed, dt_s),
                Phase::Lift => {
                    let start = *self.lift_start_s.get_or_insert(t_s);
                    if t_s - start >= p.lift_s {
                        self.carrying = true;
                        None
                    } else {
                        Some(Command::default())
                    }
                }
                Phase::Spin => {
                    let remaining = p.spin_turns * TAU - self.spun_rad;
                    if remaining <= SPIN_EPS_RAD {
                        None
                    } else {
                        Some(self.turn_cmd(remaining, dt_s))
                    }
                }
                Phase::Face => self.turn_to_point(self.back[0], believed, dt_s),
                Phase::Return { leg } => self.drive_to(self.back[leg], believed, dt_s),
                Phase::Align => {
                    let err = wrap_angle(self.start_yaw - believed.yaw);
                    if err.abs() <= p.heading_tolerance_rad {
                        None
                    } else {
                        Some(self.turn_cmd(err, dt_s))
                    }
                }
                Phase::Done => Some(Command::default()),
            };
            match cmd {
                Some(c) => return c,
                None => {
                    self.advance();
                    self.history.push((self.phase, t_s));
                }
            }
        }
        Command::default()
    }

    /// Moves to the next phase.
    fn advance(&mut self) {
        self.rotating = false;
        self.phase = match self.phase {
            Phase::Outbound { leg } if leg + 1 < self.outbound.len() => {
                Phase::Outbound { leg: leg + 1 }
            }
            Phase::Outbound { .. } => Phase::FaceCube,
            Phase::FaceCube => Phase::Lift,
            Phase::Lift => {
                self.spun_rad = 0.0;
                Phase::Spin
            }
            Phase::Spin => Phase::Face,
            Phase::Face => Phase::Return { leg: 0 },
            Phase::Return { leg } if leg + 1 < self.back.len() => Phase::Return { leg: leg + 1 },
            Phase::Return { .. } => Phase::Align,
            Phase::Align | Phase::Done => Phase::Done,
        };
    }

    /// A turn in place by `err` radians (signed): proportional, at least the minimum rate, at
    /// most the limit and never past the target in one step.
    fn turn_cmd(&self, err: f64, dt_s: f64) -> Command {
        let p = &self.params;
        let rate = (p.heading_gain_per_s * err.abs())
            .max(p.min_turn_fraction * p.turn_radps)
            .min(p.turn_radps)
            .min(err.abs() / dt_s);
        Command {
            v_mps: 0.0,
            omega_radps: rate.copysign(err),
        }
    }

    /// Turns in place to face `target`; `None` once facing it (or standing on it).
    fn turn_to_point(&self, target: Point2<f64>, believed: Pose2, dt_s: f64) -> Option<Command> {
        let (dx, dy) = (target.x - believed.x, target.y - believed.y);
        if dx.hypot(dy) < FACE_MIN_DISTANCE_M {
            return None;
        }
        let err = wrap_angle(dy.atan2(dx) - believed.yaw);
        if err.abs() <= self.params.heading_tolerance_rad {
            None
        } else {
            Some(self.turn_cmd(err, dt_s))
        }
    }

    /// One step of a leg to `target`; `None` once within the waypoint tolerance.
    fn drive_to(&mut self, target: Point2<f64>, believed: Pose2, dt_s: f64) -> Option<Command> {
        let p = self.params;
        let (dx, dy) = (target.x - believed.x, target.y - believed.y);
        let dist = dx.hypot(dy);
        let err = wrap_angle(dy.atan2(dx) - believed.yaw);
        // Within the tolerance the robot drives straight on until the waypoint is abeam (so
        // that it does not stop a tolerance short of every point) and never turns for it.
        if dist <= p.waypoint_tolerance_m {
            let along = dist * err.cos();
            if along <= ARRIVED_FRACTION * p.waypoint_tolerance_m {
                return None;
            }
            return Some(Command {
                v_mps: (p.min_speed_fraction * p.cruise_mps).min(along / dt_s),
                omega_radps: 0.0,
            });
        }
        if err.abs() > p.turn_in_place_rad {
            self.rotating = true;
        } else if err.abs() <= p.heading_tolerance_rad {
            self.rotating = false;
        }
        if self.rotating {
            return Some(self.turn_cmd(err, dt_s));
        }
        let slow = (dist / p.slow_radius_m).clamp(p.min_speed_fraction, 1.0);
        let v = (p.cruise_mps * slow * err.cos()).min(dist / dt_s).max(0.0);
        let omega = (p.heading_gain_per_s * err)
            .clamp(-p.turn_radps, p.turn_radps)
            .clamp(-err.abs() / dt_s, err.abs() / dt_s);
        Some(Command {
            v_mps: v,
            omega_radps: omega,
        })
    }

    /// The current phase.
    pub fn phase(&self) -> Phase {
        self.phase
    }

    /// Whether the cube is lifted.
    pub fn carrying(&self) -> bool {
        self.carrying
    }

    /// Whether the mission is over.
    pub fn done(&self) -> bool {
        self.phase == Phase::Done
    }

    /// The waypoints of the way back, world frame (metres): the outbound points reversed
    /// without the pick-up point, then the start.
    pub fn return_waypoints(&self) -> &[Point2<f64>] {
        &self.back
    }

    /// Every phase entered so far, in order, with the time (seconds) of the update that
    /// entered it; a phase that had nothing to do (e.g. already facing the cube) is listed
    /// at the same time as the next one.
    pub fn history(&self) -> &[(Phase, f64)] {
        &self.history
    }

    /// Odometry rotation counted in the spin so far, radians (0 before it).
    pub fn spun_rad(&self) -> f64 {
        self.spun_rad
    }

    /// The parameters.
    pub fn params(&self) -> &ControllerParams {
        &self.params
    }
}

/// Inside the waypoint tolerance, a waypoint less than this fraction of the tolerance ahead
/// is reached.
const ARRIVED_FRACTION: f64 = 0.05;

/// The spin is complete within this much odometry rotation, radians (rounding of the
/// unwrapped sum).
const SPIN_EPS_RAD: f64 = 1e-9;

/// Closer than this to a point to face, the bearing is meaningless and the turn is skipped,
/// metres.
const FACE_MIN_DISTANCE_M: f64 = 1e-3;

#[cfg(test)]
mod tests {
    //! Tolerances:
    //! - `DT`: 0.02 s control step (50 Hz).
    //! - `LIMIT_EPS`: 1e-12, rounding slack on the command limits.
    //! - `SPIN_TOL`: 1e-9 rad, the spin counted by the drive's own unwrapped odometry against
    //!   `spin_turns·2π` (the controller lands on it exactly; only the sum of wrapped steps
    //!   rounds).
    //! - `MAX_T`: 300 s; the ideal mission takes about a minute.
    use super::*;
    use crate::drive::{DiffDrive, DriveModel};
    use proptest::prelude::*;
    use std::f64::consts::PI;

    const DT: f64 = 0.02;
    const LIMIT_EPS: f64 = 1e-12;
    const SPIN_TOL: f64 = 1e-9;
    const MAX_T: f64 = 300.0;

    struct Trace {
        phases: Vec<Phase>,
        final_truth: Pose2,
        spin_odom_rad: Option<f64>,
        leg0_reached_believed: Option<Pose2>,
        carrying_ok: bool,
        t: f64,
    }

    /// Runs the mission with `model`; the believed pose is the truth (or the odometry) moved
    /// rigidly by `jump` (rotation `yaw` about the start, then the shift `x, y`) from the
    /// jump's time on.
    fn mission(
        course: &Course,
        params: ControllerParams,
        model: DriveModel,
        seed: u64,
        believe_odometry: bool,
        jump: Option<(f64, Pose2)>,
    ) -> Trace {
        let mut drive = DiffDrive::new(model, course.start, seed).unwrap();
        let mut ctl = Controller::new(course, params).unwrap();
        let mut phases = Vec::new();
        let mut t = 0.0;
        let (mut spin_start, mut spin_odom_rad, mut leg0) = (None, None, None);
        let mut carrying_ok = true;
        let (c, s) = (course.start.yaw.cos(), course.start.yaw.sin());
        while !ctl.done() && t < MAX_T {
            let o = drive.odometry();
            let mut believed = if believe_odometry {
                Pose2::new(
                    course.start.x + c * o.x - s * o.y,
                    course.start.y + s * o.x + c * o.y,
                    wrap_angle(course.start.yaw + o.yaw),
                )
            } else {
                drive.truth()
            };
            if let Some((at, j)) = jump {
                if t >= at {
                    // A rigid re-anchoring (as a camera correction of the odometry
                    // frame is): rotate by j.yaw about the start, then shift.
                    let (cj, sj) = (j.yaw.cos(), j.yaw.sin());
                    let (rx, ry) = (believed.x - course.start.x, believed.y - course.start.y);
                    believed.x = course.start.x + cj * rx - sj * ry + j.x;
                    believed.y = course.start.y + sj * rx + cj * ry + j.y;
                    believed.yaw = wrap_angle(believed.yaw + j.yaw);
                }
            }
            let before = ctl.phase();
            let turned = drive.odometry_turned_rad();
            let cmd = ctl.update(believed, o, t, DT);
            let after = ctl.phase();
            assert!(cmd.v_mps.abs() <= params.cruise_mps + LIMIT_EPS, "{cmd:?}");
            assert!(
                cmd.omega_radps.abs() <= params.turn_radps + LIMIT_EPS,
                "{cmd:?}"
            );
            if after != before {
                if after == Phase::Spin {
                    spin_start = Some(turned);
                }
                if before == Phase::Spin {
                    spin_odom_rad = spin_start.map(|s0| turned - s0);
                }
                if before == (Phase::Outbound { leg: 0 }) {
                    leg0 = Some(believed);
                }
            }
            let lifted = matches!(
                after,
                Phase::Spin | Phase::Face | Phase::Return { .. } | Phase::Align | Phase::Done
            );
            carrying_ok &= ctl.carrying() == lifted;
            drive.step(cmd.v_mps, cmd.omega_radps, DT).unwrap();
            t += DT;
        }
        phases.extend(ctl.history().iter().map(|h| h.0));
        Trace {
            phases,
            final_truth: drive.truth(),
            spin_odom_rad,
            leg0_reached_believed: leg0,
            carrying_ok,
            t,
        }
    }

    fn expected_phases(course: &Course) -> Vec<Phase> {
        let n = course.outbound.len();
        let mut v: Vec<Phase> = (0..n).map(|leg| Phase::Outbound { leg }).collect();
        v.extend([Phase::FaceCube, Phase::Lift, Phase::Spin, Phase::Face]);
        v.extend((0..n).map(|leg| Phase::Return { leg }));
        v.extend([Phase::Align, Phase::Done]);
        v
    }

    fn ideal() -> DriveModel {
        DriveModel::ideal(0.0477)
    }

    #[test]
    fn ideal_drive_completes_the_course_back_at_the_start() {
        let course = Course::default_course().unwrap();
        let p = ControllerParams::default();
        let tr = mission(&course, p, ideal(), 0, false, None);
        assert!(tr.t < MAX_T, "did not finish: phases {:?}", tr.phases);
        assert_eq!(tr.phases, expected_phases(&course));
        let f = tr.final_truth;
        let dist = (f.x - course.start.x).hypot(f.y - course.start.y);
        assert!(dist <= p.waypoint_tolerance_m, "{dist} m from the start");
        let dyaw = wrap_angle(f.yaw - course.start.yaw).abs();
        assert!(
            dyaw <= p.heading_tolerance_rad,
            "{dyaw} rad off the start heading"
        );
        println!(
            "ideal mission: {:.1} s, {:.2} mm from the start, {:.2e} rad off its heading",
            tr.t,
            dist * 1e3,
            dyaw
        );
        assert!(
            tr.carrying_ok,
            "carrying() must be true exactly after the lift"
        );
    }

    #[test]
    fn the_spin_is_exactly_spin_turns_by_odometry() {
        let course = Course::default_course().unwrap();
        for turns in [2.5, 1.0, 0.3] {
            let p = ControllerParams {
                spin_turns: turns,
                ..ControllerParams::default()
            };
            // A drive with errors: the spin is counted by odometry, not by the truth.
            let tr = mission(&course, p, DriveModel::cozmo(), 3, true, None);
            let spun = tr.spin_odom_rad.expect("the spin ended");
            assert!(
                (spun - turns * TAU).abs() < SPIN_TOL,
                "spun {spun} rad by odometry against {}",
                turns * TAU
            );
        }
    }

    #[test]
    fn a_believed_pose_jump_mid_leg_still_reaches_the_waypoint() {
        let course = Course::default_course().unwrap();
        let p = ControllerParams::default();
        let w0 = course.outbound[0];
        let leg_s = (w0.x - course.start.x).hypot(w0.y - course.start.y) / p.cruise_mps;
        for jump in [
            Pose2::new(0.03, -0.02, 0.2),
            Pose2::new(-0.02, 0.04, -0.6),
            Pose2::new(0.0, 0.0, 3.0),
        ] {
            let tr = mission(&course, p, ideal(), 0, false, Some((0.5 * leg_s, jump)));
            let b = tr.leg0_reached_believed.expect("leg 0 ended");
            let d = (b.x - w0.x).hypot(b.y - w0.y);
            assert!(
                d <= p.waypoint_tolerance_m,
                "jump {jump:?}: {d} m from the waypoint"
            );
            assert_eq!(tr.phases, expected_phases(&course), "jump {jump:?}");
        }
    }

    #[test]
    fn odometry_alone_completes_but_ends_off_the_start() {
        // With the Cozmo drive and the odometry as the belief, the mission completes (the
        // controller sees no error) and the truth ends off the start by the drift: bounds
        // [waypoint tolerance, 0.5 m] for the median (the course is about 1 m long).
        let course = Course::default_course().unwrap();
        let p = ControllerParams::default();
        let mut pos = Vec::new();
        let mut yaw = Vec::new();
        for seed in 0..20 {
            let tr = mission(&course, p, DriveModel::cozmo(), seed, true, None);
            assert_eq!(tr.phases, expected_phases(&course), "seed {seed}");
            let f = tr.final_truth;
            pos.push((f.x - course.start.x).hypot(f.y - course.start.y));
            yaw.push(wrap_angle(f.yaw - course.start.yaw).abs());
        }
        pos.sort_by(f64::total_cmp);
        yaw.sort_by(f64::total_cmp);
        let pm = 0.5 * (pos[9] + pos[10]);
        println!(
            "odometry alone on the default course, 20 seeds: final position error median \
             {:.1} mm, max {:.1} mm; heading median {:.2}°, max {:.2}°",
            pm * 1e3,
            pos[19] * 1e3,
            (0.5 * (yaw[9] + yaw[10])).to_degrees(),
            yaw[19].to_degrees()
        );
        assert!(
            (p.waypoint_tolerance_m..=0.5).contains(&pm),
            "median final error {pm} m"
        );
    }

    #[test]
    fn invalid_params_and_courses_are_rejected() {
        let course = Course::default_course().unwrap();
        let d = ControllerParams::default();
        let cases = [
            (
                "cruise_mps",
                ControllerParams {
                    cruise_mps: 0.0,
                    ..d
                },
            ),
            (
                "turn_radps",
                ControllerParams {
                    turn_radps: f64::NAN,
                    ..d
                },
            ),
            (
                "waypoint_tolerance_m",
                ControllerParams {
                    waypoint_tolerance_m: -0.01,
                    ..d
                },
            ),
            (
                "spin_turns",
                ControllerParams {
                    spin_turns: -1.0,
                    ..d
                },
            ),
            (
                "lift_s",
                ControllerParams {
                    lift_s: f64::INFINITY,
                    ..d
                },
            ),
            (
                "turn_in_place_rad",
                ControllerParams {
                    turn_in_place_rad: 0.001,
                    ..d
                },
            ),
            (
                "min_speed_fraction",
                ControllerParams {
                    min_speed_fraction: 1.5,
                    ..d
                },
            ),
        ];
        for (want, p) in cases {
            match Controller::new(&course, p) {
                Err(SimError::BadParameter { name, .. }) => assert_eq!(name, want),
                other => panic!("{want}: {other:?}"),
            }
        }
        let mut empty = course.clone();
        empty.outbound.clear();
        assert!(matches!(
            Controller::new(&empty, d),
            Err(SimError::BadParameter {
                name: "course.outbound",
                ..
            })
        ));
        let mut bad = course;
        bad.cube.x = f64::NAN;
        assert!(Controller::new(&bad, d).is_err());
    }

    #[test]
    fn non_finite_input_stops_the_robot() {
        let course = Course::default_course().unwrap();
        let mut c = Controller::new(&course, ControllerParams::default()).unwrap();
        let nan = Pose2::new(f64::NAN, 0.0, 0.0);
        assert_eq!(c.update(nan, Pose2::default(), 0.0, DT), Command::default());
        assert_eq!(
            c.update(course.start, Pose2::default(), 0.0, 0.0),
            Command::default()
        );
        assert_eq!(c.phase(), Phase::Outbound { leg: 0 });
    }

    #[test]
    fn a_jittery_belief_still_completes_near_the_start() {
        // Believed = truth + Gaussian jitter at every update (σ 2 mm, 0.01 rad: a noisy
        // camera correction each step). Bounds: the final truth within the waypoint tolerance
        // + 4σ of the start and within the heading tolerance + 4σ of its heading.
        let (sx, syaw) = (0.002, 0.01);
        let course = Course::default_course().unwrap();
        let p = ControllerParams::default();
        let mut rng = crate::SimRng::new(11);
        let mut drive = DiffDrive::new(ideal(), course.start, 0).unwrap();
        let mut ctl = Controller::new(&course, p).unwrap();
        let mut t = 0.0;
        while !ctl.done() && t < MAX_T {
            let tr = drive.truth();
            let (gx, gy) = rng.gaussian_pair();
            let believed = Pose2::new(
                tr.x + sx * gx,
                tr.y + sx * gy,
                wrap_angle(tr.yaw + syaw * rng.gaussian()),
            );
            let cmd = ctl.update(believed, drive.odometry(), t, DT);
            drive.step(cmd.v_mps, cmd.omega_radps, DT).unwrap();
            t += DT;
        }
        assert!(ctl.done(), "not done after {t} s in {:?}", ctl.phase());
        let f = drive.truth();
        let dist = (f.x - course.start.x).hypot(f.y - course.start.y);
        let dyaw = wrap_angle(f.yaw - course.start.yaw).abs();
        println!(
            "jittery belief: {t:.1} s, {:.2} mm, {dyaw:.4} rad",
            dist * 1e3
        );
        assert!(
            dist <= p.waypoint_tolerance_m + 4.0 * sx,
            "{dist} m from the start"
        );
        assert!(
            dyaw <= p.heading_tolerance_rad + 4.0 * syaw,
            "{dyaw} rad off"
        );
    }

    /// A course from a start pose and steps (heading change, length) between waypoints.
    fn random_course(yaw0: f64, steps: &[(f64, f64)], cube_dir: f64) -> Course {
        let mut course = Course::default_course().unwrap();
        course.start = Pose2::new(0.1, -0.2, yaw0);
        course.outbound.clear();
        let (mut x, mut y, mut h) = (0.1, -0.2, yaw0);
        for &(dh, len) in steps {
            h += dh;
            x += len * h.cos();
            y += len * h.sin();
            course.outbound.push(Point2::new(x, y));
        }
        let c = h + cube_dir;
        course.cube = Pose2::new(x + 0.06 * c.cos(), y + 0.06 * c.sin(), 0.0);
        course
    }

    proptest! {
        #![proptest_config(crate::test_seed::config(24))]

        #[test]
        fn any_course_is_completed_with_an_ideal_drive(
            yaw0 in -PI..PI,
            steps in proptest::collection::vec((-2.0..2.0f64, 0.05..0.4f64), 1..5),
            cube_dir in -PI..PI,
        ) {
            let course = random_course(yaw0, &steps, cube_dir);
            let p = ControllerParams::default();
            let tr = mission(&course, p, ideal(), 0, false, None);
            prop_assert_eq!(&tr.phases, &expected_phases(&course));
            let f = tr.final_truth;
            let dist = (f.x - course.start.x).hypot(f.y - course.start.y);
            prop_assert!(dist <= p.waypoint_tolerance_m, "{} m from the start", dist);
            let dyaw = wrap_angle(f.yaw - course.start.yaw).abs();
            prop_assert!(dyaw <= p.heading_tolerance_rad, "{} rad", dyaw);
            prop_assert!(tr.carrying_ok);
        }
    }

    proptest! {
        #![proptest_config(crate::test_seed::config(256))]

        #[test]
        fn commands_stay_within_limits_from_any_pose(
            poses in proptest::collection::vec((-2.0..2.0f64, -2.0..2.0f64, -4.0..4.0f64), 1..60),
            dt in 0.001..0.5f64,
        ) {
            let course = Course::default_course().unwrap();
            let p = ControllerParams::default();
            let mut c = Controller::new(&course, p).unwrap();
            for (i, (x, y, yaw)) in poses.into_iter().enumerate() {
                let pose = Pose2::new(x, y, yaw);
                let cmd = c.update(pose, pose, i as f64 * dt, dt);
                prop_assert!(cmd.v_mps.is_finite() && cmd.omega_radps.is_finite());
                prop_assert!(cmd.v_mps.abs() <= p.cruise_mps + LIMIT_EPS);
                prop_assert!(cmd.omega_radps.abs() <= p.turn_radps + LIMIT_EPS);
            }
        }
    }
}
