//! The experiment: the course driven by odometry alone and by odometry corrected with the
//! overhead camera localizer, over several seeds, with the statistics of the results.
//!
//! # A run
//! A fixed-step loop at `control_hz` (step `n` at `t = n / control_hz`). Each step:
//! 1. **Camera** (camera condition, every `round(control_hz / camera_fps)` steps): the
//!    [`CourseRenderer`] renders the *true* pose (and the cube, carried or not) with a noise
//!    seed drawn from the run's seed and the frame number, and the grey image alone goes as a
//!    [`Frame`] (no truth attached) over a channel to a [`FrameSource`] read by a real
//!    [`Tracker`] running the [`Localizer`] of [`course_localizer`]. The odometry pose at
//!    that instant is kept with the frame.
//! 2. **Correction**, `round(camera_latency_s · control_hz)` steps after a frame's capture
//!    (the simulated processing latency; 100 ms in the demo): the simulation waits for the
//!    tracker's state of exactly that frame (lockstep: the source processes every frame and
//!    the states come through a lossless subscription, so nothing depends on thread timing).
//!    When the state reports the robot seen in that frame (not a remembered, stale pose), the
//!    conversion is recomputed with [`OdometryConversion::from_pair`] from (the tracker's
//!    world pose, the odometry pose at that frame's capture), as the server's odometry reply
//!    computes it.
//! 3. **Belief**: `conversion.to_world(odometry)`. The conversion starts as the pair (start
//!    pose, odometry origin): the robot knows where it starts. Without the camera, or before
//!    the first sighting, that is odometry alone.
//! 4. **Score**: clearance of the true footprint ([`Course::clearance_m`], the carried cube
//!    included); a contact is a run of steps with clearance ≤ 0.
//! 5. **Control**: [`Controller::update`] with the believed pose, the raw odometry (which
//!    counts the spin) and the time; then [`DiffDrive::step`] moves the truth and the odometry
//!    with the drive's errors (slip drawn from the run's seed).
//!
//! The truth only renders frames and scores the run; it never enters the camera path.
//!
//! # Metrics ([`RunResult`])
//! - final position error: true final position against `course.start`;
//! - final heading error: true final yaw against `course.start.yaw` (after the align phase);
//! - heading error after the turns: at the step the controller leaves [`Phase::Spin`], the
//!   true yaw against the bearing from the true position to `course.start` ("so that it
//!   should face back towards its start"); a run that never finishes the spin is measured at
//!   its end;
//! - min clearance and contacts over every control step; frames rendered, frames in which
//!   the localizer saw the robot (frames captured within the latency of the end included,
//!   though they corrected nothing); completed (the controller reached `Done` before
//!   `max_time_s`).
//!
//! The trace holds every `round(control_hz / trace_hz)`-th step and every camera frame.
//!
//! # Determinism
//! A run depends only on the configuration and its seed: the drive's slip and the render
//! noise come from the seed, the control loop is single-threaded, and the tracker sees every
//! frame in order and is waited for ([`RunResult`]s of two runs compare equal, trace
//! included; `tests/experiment.rs`).
//!
//! # Speed
//! Every camera frame is a full 1920x1080 render plus detection and pose, about 0.04 s of CPU
//! in release. Measured with `experiment_demo` (overcam-tools) on the shared 2-core machine with
//! other builds running (load average 4-5): the demo defaults (5 seeds, camera at 5 Hz, 1087
//! frames) took 46 s of CPU in 24 s of wall time with two runs at once and 39 s with one (a
//! run alternates between rendering and localizing, since the next frame needs the last
//! correction); at a load average of 8 the same 46 s of CPU took 51 s. Camera at 1 Hz:
//! 11 s of CPU, 5.7 s of wall time. `tests/experiment.rs` (debug, camera at 1 Hz: three
//! seeds, the bypass run and two short determinism runs) takes about one minute.

use super::controller::{Controller, ControllerParams, Phase};
use super::course::{Course, CourseRenderer, CubeState};
use super::drive::{DiffDrive, DriveModel};
use super::error::{non_negative, positive};
use super::rng::mix64;
use super::SimError;
use overcam::aruco::{CornerRefine, Detector, DetectorParameters, Dictionary};
use overcam::localize::odometry::wrap_angle;
use overcam::localize::source::{Frame, FrameSource, SourceError};
use overcam::localize::tracker::{RecvError, Subscription};
use overcam::localize::{
    LocalizeError, Localizer, OdometryConversion, Pose2, Tracker, TrackerConfig,
};
use serde::Serialize;
use std::collections::VecDeque;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc::{channel, Receiver, Sender};
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// How the robot navigates.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Condition {
    /// Wheel odometry alone.
    Odometry,
    /// Odometry corrected with the overhead camera (the real pipeline through the tracker).
    Camera,
}

impl Condition {
    /// Both conditions, odometry first.
    pub const ALL: [Condition; 2] = [Condition::Odometry, Condition::Camera];

    /// Its name in tables and `results.json`.
    pub fn name(self) -> &'static str {
        match self {
            Condition::Odometry => "odometry",
            Condition::Camera => "camera",
        }
    }
}

/// Everything a run depends on.
#[derive(Debug, Clone, PartialEq)]
pub struct ExperimentConfig {
    /// The course (and camera).
    pub course: Course,
    /// The drive and its errors.
    pub drive: DriveModel,
    /// The controller.
    pub controller: ControllerParams,
    /// Control and odometry rate, hertz.
    pub control_hz: f64,
    /// Camera frame rate, hertz.
    pub camera_fps: f64,
    /// A run that has not finished after this long is stopped (and reported), seconds.
    pub max_time_s: f64,
    /// The seeds (one run per seed and condition).
    pub seeds: Vec<u64>,
    /// Simulated processing latency: the state of a frame captured at `t` is applied from
    /// the first control step at or after `t + camera_latency_s` on, seconds.
    pub camera_latency_s: f64,
    /// Rate of the trace, hertz (camera frames are recorded as well).
    pub trace_hz: f64,
    /// The marker id the camera renders on the robot; `None` is the course's
    /// `robot.marker_id` (the one the localizer tracks). Another id makes the robot
    /// invisible to the localizer: the test that the correction only flows through detection.
    pub rendered_marker_id: Option<u32>,
    /// Runs [`run_experiment`] executes at once (each camera run renders in its own thread;
    /// rendering and detection already use every core).
    pub parallel_runs: usize,
}

/// One recorded instant of a run.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TraceSample {
    /// Time since the start, seconds.
    pub t_s: f64,
    /// The true pose, world frame.
    #[serde(serialize_with = "pose_json")]
    pub truth: Pose2,
    /// The pose the controller navigated by, world frame.
    #[serde(serialize_with = "pose_json")]
    pub believed: Pose2,
    /// Raw odometry expressed in the world frame through the start pose (what odometry alone
    /// believes).
    #[serde(serialize_with = "pose_json")]
    pub odometry: Pose2,
    /// Whether a camera frame at this instant saw the robot (always false without camera).
    pub seen: bool,
    /// Clearance to the nearest obstacle, metres.
    pub clearance_m: f64,
    /// Whether the cube was on the floor or carried.
    #[serde(skip)]
    pub cube: CubeState,
}

/// The outcome of one run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunResult {
    /// Seed of the drive errors and the camera noise.
    pub seed: u64,
    /// How it navigated.
    pub condition: Condition,
    /// Whether the controller reached its end before `max_time_s`.
    pub completed: bool,
    /// Distance between the true final position and the start, metres.
    pub final_position_error_m: f64,
    /// Absolute difference between the true final heading and the intended one, radians.
    pub final_heading_error_rad: f64,
    /// Absolute heading error right after the spin (against facing back towards the start),
    /// radians.
    pub heading_error_after_turns_rad: f64,
    /// Smallest clearance to a wall or the gateway over the run, metres (≤ 0: contact).
    pub min_clearance_m: f64,
    /// Separate contacts with a wall or the gateway.
    pub collisions: u32,
    /// Camera frames rendered (0 without camera).
    pub frames: u64,
    /// Camera frames in which the localizer reported the robot.
    pub frames_seen: u64,
    /// Duration of the run, seconds of simulated time.
    pub duration_s: f64,
    /// The trace at the control rate (or a decimation of it).
    pub trace: Vec<TraceSample>,
}

impl std::fmt::Display for RunResult {
    /// One line with the run's outcome (for logs and test failures).
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "seed {} {:>8}: completed {} final {:.2} mm {:.2}° after turns {:.2}° min clearance \
             {:.1} mm contacts {} seen {}/{} in {:.1} s",
            self.seed,
            self.condition.name(),
            self.completed,
            self.final_position_error_m * 1e3,
            self.final_heading_error_rad.to_degrees(),
            self.heading_error_after_turns_rad.to_degrees(),
            self.min_clearance_m * 1e3,
            self.collisions,
            self.frames_seen,
            self.frames,
            self.duration_s
        )
    }
}

/// Median and maximum of one statistic over the seeds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Spread {
    /// Median.
    pub median: f64,
    /// Maximum.
    pub max: f64,
}

impl Spread {
    /// Median and maximum of `values` (NaN-free); zeros for an empty list.
    pub fn of(values: &[f64]) -> Self {
        let mut v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
        if v.is_empty() {
            return Self {
                median: 0.0,
                max: 0.0,
            };
        }
        v.sort_by(f64::total_cmp);
        let n = v.len();
        let median = if n % 2 == 1 {
            v[n / 2]
        } else {
            0.5 * (v[n / 2 - 1] + v[n / 2])
        };
        Self {
            median,
            max: v[n - 1],
        }
    }
}

/// One condition's statistics over the seeds (the `results.json` contract).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ConditionSummary {
    /// Runs summarised.
    pub runs: usize,
    /// Runs that finished in time.
    pub completed: usize,
    /// Final position error, millimetres.
    pub final_position_error_mm: Spread,
    /// Final heading error, degrees.
    pub final_heading_error_deg: Spread,
    /// Heading error after the 2.5 turns, degrees.
    pub heading_error_after_turns_deg: Spread,
    /// Smallest clearance of each run, millimetres (median and max of the per-run minima; the
    /// worst run is `worst_clearance_mm`).
    pub min_clearance_mm: Spread,
    /// The smallest clearance of any run, millimetres.
    pub worst_clearance_mm: f64,
    /// Contacts with walls or the gateway, summed over the runs.
    pub collisions: u32,
    /// Runs with at least one contact.
    pub runs_with_collisions: usize,
    /// Share of camera frames in which the localizer saw the robot, `[0, 1]` (0 without
    /// camera).
    pub seen_share: f64,
}

/// Everything the experiment produced.
#[derive(Debug, Clone, PartialEq)]
pub struct ExperimentResults {
    /// The configuration it ran.
    pub config: ExperimentConfig,
    /// Every run, by seed then condition.
    pub runs: Vec<RunResult>,
}

impl ExperimentResults {
    /// The statistics of one condition.
    pub fn summary(&self, condition: Condition) -> ConditionSummary {
        let runs: Vec<&RunResult> = self
            .runs
            .iter()
            .filter(|r| r.condition == condition)
            .collect();
        let pick = |f: &dyn Fn(&RunResult) -> f64| runs.iter().map(|r| f(r)).collect::<Vec<_>>();
        let frames: u64 = runs.iter().map(|r| r.frames).sum();
        let seen: u64 = runs.iter().map(|r| r.frames_seen).sum();
        ConditionSummary {
            runs: runs.len(),
            completed: runs.iter().filter(|r| r.completed).count(),
            final_position_error_mm: Spread::of(&pick(&|r| r.final_position_error_m * 1e3)),
            final_heading_error_deg: Spread::of(&pick(&|r| r.final_heading_error_rad.to_degrees())),
            heading_error_after_turns_deg: Spread::of(&pick(&|r| {
                r.heading_error_after_turns_rad.to_degrees()
            })),
            min_clearance_mm: Spread::of(&pick(&|r| r.min_clearance_m * 1e3)),
            worst_clearance_mm: runs
                .iter()
                .map(|r| r.min_clearance_m * 1e3)
                .fold(f64::INFINITY, f64::min),
            collisions: runs.iter().map(|r| r.collisions).sum(),
            runs_with_collisions: runs.iter().filter(|r| r.collisions > 0).count(),
            seen_share: if frames == 0 {
                0.0
            } else {
                seen as f64 / frames as f64
            },
        }
    }
}

impl ExperimentResults {
    /// The `results.json` document: `{"conditions": {"odometry": {..}, "camera": {..}},
    /// "seeds": [..], "runs": [..]}`, each condition a [`ConditionSummary`] and each run a
    /// [`RunResult`] without its trace.
    pub fn to_json(&self) -> serde_json::Value {
        let runs: Vec<serde_json::Value> = self
            .runs
            .iter()
            .map(|r| {
                let mut v = serde_json::to_value(r).unwrap_or(serde_json::Value::Null);
                if let Some(o) = v.as_object_mut() {
                    o.remove("trace");
                }
                v
            })
            .collect();
        let mut conditions = serde_json::Map::new();
        for c in Condition::ALL {
            conditions.insert(
                c.name().into(),
                serde_json::to_value(self.summary(c)).unwrap_or(serde_json::Value::Null),
            );
        }
        serde_json::json!({
            "conditions": conditions,
            "seeds": self.config.seeds,
            "camera_fps": self.config.camera_fps,
            "control_hz": self.config.control_hz,
            "runs": runs,
        })
    }
}

impl ExperimentConfig {
    /// The demo: the default course, [`DriveModel::cozmo`], the default controller with a
    /// [`DEFAULT_WAYPOINT_TOLERANCE_M`] waypoint tolerance, control
    /// at [`DEFAULT_CONTROL_HZ`], the camera at [`DEFAULT_CAMERA_FPS`] with
    /// [`DEFAULT_CAMERA_LATENCY_S`], stopped after [`DEFAULT_MAX_TIME_S`], seeds `1..=seeds`.
    ///
    /// # Errors
    /// Never in practice (the course constants are valid).
    pub fn default_demo(seeds: usize) -> Result<Self, SimError> {
        Ok(Self {
            course: Course::default_course()?,
            drive: DriveModel::cozmo(),
            controller: ControllerParams {
                waypoint_tolerance_m: DEFAULT_WAYPOINT_TOLERANCE_M,
                ..ControllerParams::default()
            },
            control_hz: DEFAULT_CONTROL_HZ,
            camera_fps: DEFAULT_CAMERA_FPS,
            max_time_s: DEFAULT_MAX_TIME_S,
            seeds: (1..=seeds as u64).collect(),
            camera_latency_s: DEFAULT_CAMERA_LATENCY_S,
            trace_hz: DEFAULT_TRACE_HZ,
            rendered_marker_id: None,
            parallel_runs: DEFAULT_PARALLEL_RUNS,
        })
    }

    /// Checks the rates and times and turns them into whole control steps.
    fn timing(&self) -> Result<Timing, SimError> {
        positive("control_hz", self.control_hz)?;
        positive("camera_fps", self.camera_fps)?;
        positive("trace_hz", self.trace_hz)?;
        positive("max_time_s", self.max_time_s)?;
        non_negative("camera_latency_s", self.camera_latency_s)?;
        if self.camera_fps > self.control_hz {
            return Err(SimError::BadParameter {
                name: "camera_fps",
                value: self.camera_fps,
                requirement: "at most control_hz (one frame per control step at most)",
            });
        }
        if self.trace_hz > self.control_hz {
            return Err(SimError::BadParameter {
                name: "trace_hz",
                value: self.trace_hz,
                requirement: "at most control_hz",
            });
        }
        if self.max_time_s * self.control_hz > MAX_STEPS as f64 {
            return Err(SimError::BadParameter {
                name: "max_time_s",
                value: self.max_time_s,
                requirement: "at most MAX_STEPS control steps long",
            });
        }
        let steps = |rate: f64| ((self.control_hz / rate).round() as u64).max(1);
        Ok(Timing {
            dt_s: 1.0 / self.control_hz,
            frame_steps: steps(self.camera_fps),
            latency_steps: (self.camera_latency_s * self.control_hz).round() as u64,
            trace_steps: steps(self.trace_hz),
            max_steps: (self.max_time_s * self.control_hz).ceil() as u64,
        })
    }

    /// The course as the camera renders it: the robot wears `rendered_marker_id` when set.
    fn rendered_course(&self) -> Course {
        let mut course = self.course.clone();
        if let Some(id) = self.rendered_marker_id {
            course.robot.marker_id = id;
        }
        course
    }
}

/// Waypoint tolerance of the demo's controller, metres: the controller counts a point reached
/// once it is abeam within the tolerance, so a robot arriving a little off the line ends up to
/// a tolerance away from it sideways; 2 mm keeps that share of the final position error small
/// against the 10 mm (the controller's default of 10 mm would allow all of it).
pub const DEFAULT_WAYPOINT_TOLERANCE_M: f64 = 0.002;
/// Control and odometry rate of the demo, hertz (the robot's odometry runs at tens of hertz).
pub const DEFAULT_CONTROL_HZ: f64 = 50.0;
/// Camera frame rate of the demo, hertz. A webcam gives 30, but every frame is rendered and
/// localized at 1920x1080 (about 0.04 s of CPU per frame in release), and the demo must end
/// well under a minute on two cores: at 5 Hz the default 5 seeds are 1087 frames, 46 s of
/// CPU and 24 s of wall time with two runs at once (see the module doc's speed section). It
/// corrects the odometry every 16 mm of travel at the cruise speed; 1 Hz ends as close
/// (0.2-0.3 mm over seeds 1-5) with the same clearance.
pub const DEFAULT_CAMERA_FPS: f64 = 5.0;
/// Processing latency of the demo's camera, seconds: a frame captured at `t` corrects the
/// navigation from `t + latency` on (capture, detection and the network of a real setup).
pub const DEFAULT_CAMERA_LATENCY_S: f64 = 0.1;
/// Trace rate, hertz (camera frames are recorded too).
pub const DEFAULT_TRACE_HZ: f64 = 10.0;
/// A run still going after this is stopped and reported as not completed, seconds.
pub const DEFAULT_MAX_TIME_S: f64 = 120.0;
/// Runs [`run_experiment`] executes at once by default: a run alternates between rendering
/// and localizing (the next frame needs the correction of the last one), so two runs keep
/// both cores busier.
pub const DEFAULT_PARALLEL_RUNS: usize = 2;
/// Longest run accepted, control steps (memory of the trace).
pub const MAX_STEPS: u64 = 10_000_000;
/// How long the simulation waits for the tracker's state of one frame (a frame takes well
/// under a second; this only catches a stuck pipeline).
pub const STATE_TIMEOUT: Duration = Duration::from_secs(300);

/// The configuration in whole control steps.
#[derive(Debug, Clone, Copy)]
struct Timing {
    dt_s: f64,
    frame_steps: u64,
    latency_steps: u64,
    trace_steps: u64,
    max_steps: u64,
}

/// The localizer the experiment's camera path uses: the course's camera and dictionary,
/// [`Course::localizer_config`] (the floor markers as the world map, the robot's marker id at
/// the robot's height), sub-pixel corners as `overcam localize`.
///
/// # Errors
/// An unknown dictionary or an inconsistent configuration (e.g. the robot reusing a floor id).
pub fn course_localizer(course: &Course) -> Result<Localizer, SimError> {
    let dictionary = Dictionary::load(&course.arena.dictionary)?;
    let params = DetectorParameters {
        corner_refinement_method: CornerRefine::Subpix,
        ..DetectorParameters::default()
    };
    let detector = Detector::new(dictionary, params).map_err(LocalizeError::from)?;
    let config = course.localizer_config();
    Ok(Localizer::new(course.arena.camera, detector, config)?)
}

/// Frames handed over by the simulation, one at a time; every frame is processed.
struct ChannelSource {
    frames: Receiver<Frame>,
}

impl FrameSource for ChannelSource {
    fn next_frame(&mut self) -> Result<Option<Frame>, SourceError> {
        // The simulation hanging up ends the source.
        Ok(self.frames.recv().ok())
    }

    fn every_frame(&self) -> bool {
        true
    }
}

/// The camera path of one run: frames go to a [`Tracker`] over a channel; its states come
/// back in order through a lossless subscription.
struct CameraLink {
    frames: Option<Sender<Frame>>,
    states: Subscription,
    tracker: Tracker,
    robot_id: u32,
}

impl CameraLink {
    fn start(course: &Course) -> Result<Self, SimError> {
        let localizer = course_localizer(course)?;
        let (tx, rx) = channel();
        let mut tracker = Tracker::new(TrackerConfig::default());
        let states = tracker.subscribe_all();
        tracker
            .run(ChannelSource { frames: rx }, localizer)
            .map_err(|e| SimError::Tracker {
                reason: format!("cannot start: {e}"),
            })?;
        Ok(Self {
            frames: Some(tx),
            states,
            tracker,
            robot_id: course.robot.marker_id,
        })
    }

    fn send(&self, frame: Frame) -> Result<(), SimError> {
        let gone = || SimError::Tracker {
            reason: "the capture thread has ended".into(),
        };
        self.frames
            .as_ref()
            .ok_or_else(gone)?
            .send(frame)
            .map_err(|_| gone())
    }

    /// Waits for the state of frame `index`: the robot's world pose when the localizer saw it
    /// in that frame (not a remembered pose).
    fn seen_in(&self, index: u64) -> Result<Option<Pose2>, SimError> {
        loop {
            let state = match self.states.recv_timeout(STATE_TIMEOUT) {
                Ok(s) => s,
                Err(RecvError::Timeout) => {
                    return Err(SimError::Tracker {
                        reason: format!(
                            "no state for frame {index} within {} s",
                            STATE_TIMEOUT.as_secs()
                        ),
                    })
                }
                Err(RecvError::Ended) => {
                    return Err(SimError::Tracker {
                        reason: self
                            .tracker
                            .failure()
                            .unwrap_or_else(|| format!("the tracker ended before frame {index}")),
                    })
                }
            };
            if !state.is_frame() || state.frame < index {
                continue;
            }
            if state.frame > index {
                return Err(SimError::Tracker {
                    reason: format!("frame {index} was skipped (got {})", state.frame),
                });
            }
            return Ok(state
                .robot(self.robot_id)
                .filter(|r| r.seen && !r.stale && r.last_seen_frame == index)
                .map(|r| r.pose.pose2()));
        }
    }
}

impl Drop for CameraLink {
    fn drop(&mut self) {
        // Hang up first: the capture thread waits on the channel.
        self.frames = None;
        self.tracker.stop();
    }
}

/// A frame whose state is not applied yet.
struct Pending {
    index: u64,
    due_step: u64,
    odom: Pose2,
    trace_at: usize,
}

/// Salt of the render noise seeds (so that drive seed `s` and noise seed `s` differ).
const RENDER_SEED_SALT: u64 = 0x6f76_6572_6361_6d21;

/// The noise seed of camera frame `frame` of a run with `seed`.
fn frame_noise_seed(seed: u64, frame: u64) -> u64 {
    mix64(seed ^ RENDER_SEED_SALT).wrapping_add(frame)
}

/// Absolute angle between the heading of `pose` and the bearing from its position to
/// `target`, radians (0 when the target is at the position).
fn heading_error_towards(pose: Pose2, target: Pose2) -> f64 {
    let (dx, dy) = (target.x - pose.x, target.y - pose.y);
    if dx == 0.0 && dy == 0.0 {
        return 0.0;
    }
    wrap_angle(dy.atan2(dx) - pose.yaw).abs()
}

/// Runs one seed under one condition.
///
/// # Errors
/// An invalid configuration, or a renderer, localizer or tracker failure.
pub fn run_once(
    config: &ExperimentConfig,
    seed: u64,
    condition: Condition,
) -> Result<RunResult, SimError> {
    let timing = config.timing()?;
    let renderer = match condition {
        Condition::Camera => Some(CourseRenderer::new(&config.rendered_course())?),
        Condition::Odometry => None,
    };
    run_with(config, &timing, seed, condition, renderer.as_ref())
}

/// Runs every seed under both conditions (by seed, then odometry before camera), at most
/// `parallel_runs` at once; the course is prepared for rendering once.
///
/// # Errors
/// An invalid configuration, or a renderer, localizer or tracker failure (the first one).
pub fn run_experiment(config: &ExperimentConfig) -> Result<ExperimentResults, SimError> {
    let timing = config.timing()?;
    let jobs: Vec<(u64, Condition)> = config
        .seeds
        .iter()
        .flat_map(|&s| Condition::ALL.map(|c| (s, c)))
        .collect();
    let renderer = if jobs.is_empty() {
        None
    } else {
        Some(CourseRenderer::new(&config.rendered_course())?)
    };
    let renderer = renderer.as_ref();
    let workers = config.parallel_runs.clamp(1, jobs.len().max(1));
    let next = AtomicUsize::new(0);
    let slots: Vec<Mutex<Option<Result<RunResult, SimError>>>> =
        jobs.iter().map(|_| Mutex::new(None)).collect();
    let work = || loop {
        let i = next.fetch_add(1, Ordering::SeqCst);
        let Some(&(seed, condition)) = jobs.get(i) else {
            break;
        };
        let r = run_with(config, &timing, seed, condition, renderer);
        let failed = r.is_err();
        *slots[i].lock().unwrap_or_else(|e| e.into_inner()) = Some(r);
        if failed {
            // Let the other workers stop early: no job after this one starts.
            next.store(jobs.len(), Ordering::SeqCst);
        }
    };
    if workers == 1 {
        work();
    } else {
        std::thread::scope(|s| {
            for _ in 0..workers {
                s.spawn(work);
            }
        });
    }
    let mut runs = Vec::with_capacity(jobs.len());
    for slot in slots {
        match slot.into_inner().unwrap_or_else(|e| e.into_inner()) {
            Some(Ok(r)) => runs.push(r),
            Some(Err(e)) => return Err(e),
            None => {}
        }
    }
    if runs.len() != jobs.len() {
        return Err(SimError::Tracker {
            reason: "a run was not executed".into(),
        });
    }
    Ok(ExperimentResults {
        config: config.clone(),
        runs,
    })
}

/// The fixed-step loop of one run (see the module doc).
fn run_with(
    config: &ExperimentConfig,
    timing: &Timing,
    seed: u64,
    condition: Condition,
    renderer: Option<&CourseRenderer>,
) -> Result<RunResult, SimError> {
    let course = &config.course;
    let dt = timing.dt_s;
    let mut drive = DiffDrive::new(config.drive, course.start, seed)?;
    let mut controller = Controller::new(course, config.controller)?;
    // The robot knows where it starts: odometry (0, 0, 0) is the start pose.
    let start_conversion = OdometryConversion::from_pair(course.start, Pose2::default())?;
    let mut conversion = start_conversion;
    let camera = match (condition, renderer) {
        (Condition::Camera, Some(r)) => Some((r, CameraLink::start(course)?)),
        (Condition::Camera, None) => {
            return Err(SimError::Tracker {
                reason: "the camera condition needs a renderer".into(),
            })
        }
        (Condition::Odometry, _) => None,
    };
    let mut pending: VecDeque<Pending> = VecDeque::new();
    let mut trace: Vec<TraceSample> = Vec::new();
    let mut seen_samples: Vec<usize> = Vec::new();
    let (mut frames, mut frames_seen) = (0u64, 0u64);
    let mut min_clearance = f64::INFINITY;
    let (mut collisions, mut touching) = (0u32, false);
    let mut after_turns: Option<f64> = None;
    let mut completed = false;
    let mut step: u64 = 0;
    loop {
        let t = step as f64 * dt;
        let truth = drive.truth();
        let odom = drive.odometry();
        let carrying = controller.carrying();
        let cube = if carrying {
            CubeState::Carried
        } else {
            CubeState::OnFloor
        };
        let mut captured = false;
        if let Some((renderer, link)) = &camera {
            if step.is_multiple_of(timing.frame_steps) {
                // The truth renders the frame; the camera path sees only the image.
                let image = renderer
                    .frame(frame_noise_seed(seed, frames), truth, cube)?
                    .image;
                link.send(Frame {
                    index: frames,
                    captured_at: Instant::now(),
                    t_s: t,
                    image,
                    path: None,
                    truth: None,
                })?;
                pending.push_back(Pending {
                    index: frames,
                    due_step: step + timing.latency_steps,
                    odom,
                    trace_at: trace.len(),
                });
                frames += 1;
                captured = true;
            }
            while let Some(p) = pending.front().filter(|p| p.due_step <= step) {
                let (index, at_capture, trace_at) = (p.index, p.odom, p.trace_at);
                pending.pop_front();
                if let Some(world) = link.seen_in(index)? {
                    // The pair (camera world pose, odometry at that frame's capture), as the
                    // server's odometry reply computes it.
                    conversion = OdometryConversion::from_pair(world, at_capture)?;
                    frames_seen += 1;
                    seen_samples.push(trace_at);
                }
            }
        }
        let believed = conversion.to_world(odom)?;
        let clearance_m = course.clearance_m(truth, carrying);
        min_clearance = min_clearance.min(clearance_m);
        let contact = clearance_m <= 0.0;
        if contact && !touching {
            collisions += 1;
        }
        touching = contact;
        if captured || step.is_multiple_of(timing.trace_steps) {
            trace.push(TraceSample {
                t_s: t,
                truth,
                believed,
                odometry: start_conversion.to_world(odom)?,
                seen: false,
                clearance_m,
                cube,
            });
        }
        for i in seen_samples.drain(..) {
            if let Some(s) = trace.get_mut(i) {
                s.seen = true;
            }
        }
        if controller.done() {
            completed = true;
            break;
        }
        if step >= timing.max_steps {
            break;
        }
        let before = controller.phase();
        let command = controller.update(believed, odom, t, dt);
        if before == Phase::Spin && controller.phase() != Phase::Spin && after_turns.is_none() {
            after_turns = Some(heading_error_towards(truth, course.start));
        }
        drive.step(command.v_mps, command.omega_radps, dt)?;
        step += 1;
    }
    if let Some((_, link)) = &camera {
        // Frames captured within the latency of the end: scored (seen or not), never applied.
        for p in pending.drain(..) {
            if link.seen_in(p.index)?.is_some() {
                frames_seen += 1;
                if let Some(s) = trace.get_mut(p.trace_at) {
                    s.seen = true;
                }
            }
        }
    }
    drop(camera);
    let end = drive.truth();
    Ok(RunResult {
        seed,
        condition,
        completed,
        final_position_error_m: (end.x - course.start.x).hypot(end.y - course.start.y),
        final_heading_error_rad: wrap_angle(end.yaw - course.start.yaw).abs(),
        heading_error_after_turns_rad: after_turns
            .unwrap_or_else(|| heading_error_towards(end, course.start)),
        min_clearance_m: min_clearance,
        collisions,
        frames,
        frames_seen,
        duration_s: step as f64 * dt,
        trace,
    })
}

fn pose_json<S: serde::Serializer>(p: &Pose2, s: S) -> Result<S::Ok, S::Error> {
    [p.x, p.y, p.yaw].serialize(s)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn config() -> ExperimentConfig {
        ExperimentConfig::default_demo(2).unwrap()
    }

    #[test]
    fn demo_config_runs_seeds_from_one() {
        let c = ExperimentConfig::default_demo(3).unwrap();
        assert_eq!(c.seeds, [1, 2, 3]);
        let t = c.timing().unwrap();
        assert_eq!(t.frame_steps, 10);
        assert_eq!(t.latency_steps, 5);
        assert_eq!(t.trace_steps, 5);
    }

    #[test]
    fn rates_and_times_are_checked() {
        let bad: [fn(&mut ExperimentConfig); 6] = [
            |c| c.control_hz = 0.0,
            |c| c.camera_fps = f64::NAN,
            |c| c.camera_fps = c.control_hz * 2.0,
            |c| c.camera_latency_s = -0.1,
            |c| c.max_time_s = 1e12,
            |c| c.trace_hz = 1e6,
        ];
        for (i, f) in bad.iter().enumerate() {
            let mut c = config();
            f(&mut c);
            assert!(c.timing().is_err(), "case {i}");
            assert!(run_once(&c, 1, Condition::Odometry).is_err(), "case {i}");
        }
    }

    #[test]
    fn heading_error_is_measured_against_the_bearing_to_the_target() {
        let target = Pose2::new(0.0, 0.0, 0.0);
        // At (1, 0) facing -x: looking straight at the target.
        let e = heading_error_towards(Pose2::new(1.0, 0.0, std::f64::consts::PI), target);
        assert!(e < 1e-12, "{e}");
        // At (0, 1) facing +x: the target is 90° to the right.
        let e = heading_error_towards(Pose2::new(0.0, 1.0, 0.0), target);
        assert!((e - std::f64::consts::FRAC_PI_2).abs() < 1e-12, "{e}");
        assert_eq!(heading_error_towards(target, target), 0.0);
    }

    #[test]
    fn frame_noise_seeds_differ_between_runs_and_frames() {
        let mut seen = std::collections::HashSet::new();
        for seed in 0..20 {
            for frame in 0..50 {
                assert!(seen.insert(frame_noise_seed(seed, frame)));
            }
        }
    }

    #[test]
    fn odometry_runs_are_deterministic_and_end_in_time() {
        let c = config();
        let a = run_once(&c, 7, Condition::Odometry).unwrap();
        let b = run_once(&c, 7, Condition::Odometry).unwrap();
        assert_eq!(a, b);
        assert_eq!((a.frames, a.frames_seen), (0, 0));
        assert!(a.duration_s <= c.max_time_s);
        assert!(a.trace.iter().all(|s| !s.seen));
        let first = a.trace.first().unwrap();
        assert_eq!(first.truth, c.course.start);
        assert_eq!(first.believed, c.course.start);
    }

    #[test]
    fn summary_counts_runs_contacts_and_frames() {
        let run = |condition, err_m: f64, collisions, frames, seen| RunResult {
            seed: 1,
            condition,
            completed: true,
            final_position_error_m: err_m,
            final_heading_error_rad: 0.0,
            heading_error_after_turns_rad: 0.0,
            min_clearance_m: 0.01 * err_m,
            collisions,
            frames,
            frames_seen: seen,
            duration_s: 1.0,
            trace: Vec::new(),
        };
        let results = ExperimentResults {
            config: config(),
            runs: vec![
                run(Condition::Odometry, 0.03, 2, 0, 0),
                run(Condition::Camera, 0.002, 0, 10, 9),
                run(Condition::Odometry, 0.05, 0, 0, 0),
                run(Condition::Camera, 0.004, 0, 10, 10),
            ],
        };
        let o = results.summary(Condition::Odometry);
        assert_eq!((o.runs, o.collisions, o.runs_with_collisions), (2, 2, 1));
        assert!((o.final_position_error_mm.median - 40.0).abs() < 1e-9);
        assert!((o.final_position_error_mm.max - 50.0).abs() < 1e-9);
        assert_eq!(o.seen_share, 0.0);
        let c = results.summary(Condition::Camera);
        assert!((c.seen_share - 0.95).abs() < 1e-12);
        let json = results.to_json();
        assert_eq!(json["runs"].as_array().unwrap().len(), 4);
        assert!(json["runs"][0].get("trace").is_none());
        assert_eq!(json["conditions"]["camera"]["runs"], 2);
    }
}
