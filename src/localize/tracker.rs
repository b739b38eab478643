//! The tracker: a capture thread and a processing thread that turn a [`FrameSource`] into a
//! stream of published [`State`]s (every robot's latest world pose, its age and whether it is
//! stale).
//!
//! Capture hands the newest frame to processing through a one-slot mailbox: when processing
//! is slower than capture, the older frame is replaced (and counted as dropped), so the
//! published pose is always the newest one can have. Sources that must not lose frames
//! ([`FrameSource::every_frame`], e.g. an image folder) make capture wait for processing
//! instead. A failing source (camera unplugged) puts the tracker in an error state; it retries
//! with exponential backoff (capped) and resumes when the source delivers again.
//!
//! Consumers read [`TrackerHandle::latest`], wait with [`TrackerHandle::next`], or [`TrackerHandle::subscribe`]
//! to a bounded queue that drops its oldest states when the consumer falls behind (a slow
//! consumer never slows capture or processing).

use super::source::{Frame, FrameSource, SourceError};
use super::{Localizer, Pose2, WorldJump, WorldPose};
use crossbeam_channel::{
    bounded, Receiver, RecvTimeoutError, SendTimeoutError, Sender, TrySendError,
};
use nalgebra::Matrix3;
use serde_json::{json, Value};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard, Weak};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// The most states one subscription queues (about 20 minutes of a 60 fps camera). The slots
/// are allocated when subscribing, so an absurd capacity is clamped here instead of failing
/// to allocate.
pub const MAX_SUBSCRIBER_CAPACITY: usize = 1 << 16;

/// Default age after which a robot's pose is stale, milliseconds.
pub const DEFAULT_STALE_MS: u64 = 500;
/// Default queue length of a [`TrackerHandle::subscribe`] subscription, states.
pub const DEFAULT_SUBSCRIBER_CAPACITY: usize = 64;

/// The constant-velocity smoother's noise model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Smoothing {
    /// Standard deviation of the unmodelled acceleration, metres per second².
    pub accel_sigma_mps2: f64,
    /// Standard deviation of the unmodelled angular acceleration, radians per second².
    pub yaw_accel_sigma_radps2: f64,
    /// Position measurement standard deviation when the localizer gives no covariance,
    /// metres.
    pub position_sigma_m: f64,
    /// Heading measurement standard deviation when the localizer gives no covariance, radians.
    pub yaw_sigma_rad: f64,
    /// A gap between sightings longer than this restarts the filter, seconds.
    pub reset_after_s: f64,
}

impl Default for Smoothing {
    fn default() -> Self {
        Self {
            accel_sigma_mps2: 0.5,
            yaw_accel_sigma_radps2: 3.0,
            position_sigma_m: 0.003,
            yaw_sigma_rad: 1f64.to_radians(),
            reset_after_s: 1.0,
        }
    }
}

/// How the tracker runs.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackerConfig {
    /// A robot whose last sighting is older than this is reported stale.
    pub stale_after: Duration,
    /// Constant-velocity smoothing of x, y, yaw (off by default).
    pub smoothing: Option<Smoothing>,
    /// First pause before retrying a failed source.
    pub backoff_initial: Duration,
    /// Longest pause between retries (the backoff doubles up to this).
    pub backoff_max: Duration,
}

impl Default for TrackerConfig {
    fn default() -> Self {
        Self {
            stale_after: Duration::from_millis(DEFAULT_STALE_MS),
            smoothing: None,
            backoff_initial: Duration::from_millis(100),
            backoff_max: Duration::from_secs(5),
        }
    }
}

/// What the latest state says about the source.
#[derive(Debug, Clone, PartialEq)]
pub enum Status {
    /// A frame was processed.
    Ok,
    /// A frame was captured but the localizer failed on it.
    FrameError {
        /// The localizer's error.
        reason: String,
    },
    /// An input was skipped (unreadable file); the poses are the previous state's.
    Skipped {
        /// The input.
        path: PathBuf,
        /// Why.
        reason: String,
    },
    /// The source failed; the tracker retries after `retry_in`.
    Retrying {
        /// The source's error.
        reason: String,
        /// Failed attempts in a row.
        attempt: u32,
        /// Pause before the next attempt.
        retry_in: Duration,
    },
    /// The source failed for good; nothing more will be published.
    Failed {
        /// The source's error.
        reason: String,
    },
}

/// One robot in a published state.
#[derive(Debug, Clone, PartialEq)]
pub struct RobotState {
    /// Marker id.
    pub id: u32,
    /// World pose at the last sighting (smoothed when smoothing is on).
    pub pose: WorldPose,
    /// Covariance of (x, y, yaw), metres² and radians², when known.
    pub covariance: Option<Matrix3<f64>>,
    /// Seen in this state's frame.
    pub seen: bool,
    /// Frame of the last sighting.
    pub last_seen_frame: u64,
    /// Capture time of the last sighting.
    pub last_seen_at: Instant,
    /// Age of the last sighting, milliseconds: when the state was published (live sources)
    /// or relative to the state's own frame (sources that process every frame, which are not
    /// real time); [`TrackerHandle::latest`] and [`TrackerHandle::next`] recompute it from the
    /// clock when read.
    pub age_ms: f64,
    /// True when `age_ms` exceeds the tracker's limit: the pose must not be trusted as
    /// current.
    pub stale: bool,
    /// The true pose in this frame (synthetic source).
    pub truth: Option<Pose2>,
}

/// The tracker's published state.
#[derive(Debug, Clone, PartialEq)]
pub struct State {
    /// Publication number (increases by one per published state, from 1).
    pub seq: u64,
    /// Source frame number of the latest processed frame.
    pub frame: u64,
    /// Source time of that frame, seconds.
    pub t_s: f64,
    /// Capture time of that frame.
    pub captured_at: Instant,
    /// Capture → publication time of that frame, milliseconds.
    pub latency_ms: f64,
    /// The frame's file (image sources).
    pub image: Option<PathBuf>,
    /// Whether the world marker was found in that frame.
    pub world_visible: bool,
    /// Whether the floor markers jumped against the fused world in that frame (a moved
    /// camera): `"world_jump": "held"` or `"reanchored"` in the line.
    pub world_jump: WorldJump,
    /// Floor markers of that frame left out of its world (partly covered, or moved while
    /// the others did not): `"floor_rejected": [ids]` in the line when there are any.
    pub floor_rejected: Vec<u32>,
    /// Robots seen at least once, by marker id.
    pub robots: Vec<RobotState>,
    /// Whether poses are smoothed.
    pub smoothed: bool,
    /// What happened.
    pub status: Status,
}

impl State {
    /// The robot with marker `id`, if it was ever seen.
    pub fn robot(&self, id: u32) -> Option<&RobotState> {
        self.robots.iter().find(|r| r.id == id)
    }

    /// True for a state published for a processed frame (not a skip or error notice).
    pub fn is_frame(&self) -> bool {
        matches!(self.status, Status::Ok | Status::FrameError { .. })
    }

    /// The state with every robot's age recomputed at `now`.
    pub fn refreshed(&self, now: Instant, stale_after: Duration) -> State {
        let mut s = self.clone();
        for r in &mut s.robots {
            let age = now.saturating_duration_since(r.last_seen_at);
            r.age_ms = age.as_secs_f64() * 1e3;
            r.stale = age > stale_after;
        }
        s
    }

    /// The state as one JSON object, the line `overcam localize` prints and the server sends:
    /// `{"frame", "t", "image"?, "world_visible", "robots": [{"id", "x", "y", "z", "yaw",
    /// "age_ms", "stale", "seen", "cov"?, "truth"?}], "latency_ms", "smoothed"?,
    /// "world_jump"?, "floor_rejected"?, ...}`;
    /// notices add `"skipped"`/`"reason"`, `"source_error"`/`"attempt"`/`"retry_in_ms"`,
    /// `"failed"` or `"error"`. Non-finite numbers become `null`; a file name that is not UTF-8
    /// is shown lossily with `"path_lossy": true` ([`crate::path_json`]).
    pub fn to_json(&self) -> Value {
        let robots: Vec<Value> = self
            .robots
            .iter()
            .map(|r| {
                let mut v = json!({
                    "id": r.id,
                    "x": num(r.pose.x),
                    "y": num(r.pose.y),
                    "z": num(r.pose.z),
                    "yaw": num(r.pose.yaw),
                    "age_ms": num((r.age_ms * 10.0).round() / 10.0),
                    "stale": r.stale,
                    "seen": r.seen,
                });
                if let Some(c) = &r.covariance {
                    v["cov"] = json!((0..3)
                        .map(|i| (0..3).map(|j| num(c[(i, j)])).collect::<Vec<_>>())
                        .collect::<Vec<_>>());
                }
                if let Some(t) = r.truth {
                    v["truth"] = json!({"x": num(t.x), "y": num(t.y), "yaw": num(t.yaw)});
                }
                v
            })
            .collect();
        let mut v = json!({
            "frame": self.frame,
            "t": num(self.t_s),
            "world_visible": self.world_visible,
            "robots": robots,
            "latency_ms": num((self.latency_ms * 1000.0).round() / 1000.0),
        });
        if let Some(p) = &self.image {
            crate::path_json::insert(&mut v, "image", p);
        }
        if self.smoothed {
            v["smoothed"] = json!(true);
        }
        if let Some(jump) = self.world_jump.name() {
            v["world_jump"] = json!(jump);
        }
        if !self.floor_rejected.is_empty() {
            v["floor_rejected"] = json!(self.floor_rejected);
        }
        match &self.status {
            Status::Ok => {}
            Status::FrameError { reason } => v["error"] = json!(reason),
            Status::Skipped { path, reason } => {
                crate::path_json::insert(&mut v, "skipped", path);
                v["reason"] = json!(reason);
            }
            Status::Retrying {
                reason,
                attempt,
                retry_in,
            } => {
                v["source_error"] = json!(reason);
                v["attempt"] = json!(attempt);
                v["retry_in_ms"] = json!(retry_in.as_millis() as u64);
            }
            Status::Failed { reason } => v["failed"] = json!(reason),
        }
        v
    }
}

fn num(x: f64) -> Value {
    if x.is_finite() {
        json!(x)
    } else {
        Value::Null
    }
}

/// Counters since the tracker started.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct TrackerStats {
    /// Frames the source delivered.
    pub captured: u64,
    /// Frames processed.
    pub processed: u64,
    /// Frames replaced in the mailbox before processing took them.
    pub dropped: u64,
    /// Inputs the source skipped (unreadable files).
    pub skipped: u64,
    /// Source errors (each followed by a retry unless fatal).
    pub source_errors: u64,
    /// States published.
    pub published: u64,
    /// States dropped from subscriber queues (slow consumers), all subscribers together.
    pub subscriber_dropped: u64,
}

#[derive(Default)]
struct Counters {
    captured: AtomicU64,
    processed: AtomicU64,
    dropped: AtomicU64,
    skipped: AtomicU64,
    source_errors: AtomicU64,
    published: AtomicU64,
    subscriber_dropped: AtomicU64,
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    // A panicking holder leaves consistent data here (plain values): keep going.
    m.lock().unwrap_or_else(|e| e.into_inner())
}

fn wait_timeout<'a, T>(c: &Condvar, g: MutexGuard<'a, T>, d: Duration) -> MutexGuard<'a, T> {
    match c.wait_timeout(g, d) {
        Ok((g, _)) => g,
        Err(e) => e.into_inner().0,
    }
}

/// Why [`Subscription::recv_timeout`] returned no state.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum RecvError {
    /// Nothing arrived in time.
    #[error("no tracker state arrived in time")]
    Timeout,
    /// The tracker has stopped and the queue is empty.
    #[error("the tracker has stopped and every state was received")]
    Ended,
}

/// The publisher's end of a subscription.
struct SubSender {
    tx: Sender<State>,
    /// A lossy queue's second receiver, through which a full queue gives up its oldest state.
    oldest: Option<Receiver<State>>,
    /// The subscription's drop counter: gone with the subscription.
    dropped: Weak<AtomicU64>,
}

impl SubSender {
    /// Queues a state; false when the receiver is gone (remove the queue).
    fn push(&self, state: &State, stop: &AtomicBool, counters: &Counters) -> bool {
        let Some(dropped) = self.dropped.upgrade() else {
            return false;
        };
        let mut state = state.clone();
        let Some(oldest) = &self.oldest else {
            // Lossless: wait for room, looking at `stop` now and then.
            loop {
                match self.tx.send_timeout(state, Duration::from_millis(50)) {
                    Ok(()) => return true,
                    Err(SendTimeoutError::Timeout(_)) if stop.load(Ordering::SeqCst) => {
                        return true
                    }
                    Err(SendTimeoutError::Timeout(s)) => state = s,
                    Err(SendTimeoutError::Disconnected(_)) => return false,
                }
            }
        };
        loop {
            match self.tx.try_send(state) {
                Ok(()) => return true,
                Err(TrySendError::Full(s)) => {
                    state = s;
                    if oldest.try_recv().is_ok() {
                        dropped.fetch_add(1, Ordering::Relaxed);
                        counters.subscriber_dropped.fetch_add(1, Ordering::Relaxed);
                    }
                }
                Err(TrySendError::Disconnected(_)) => return false,
            }
        }
    }
}

/// A consumer's queue of published states ([`TrackerHandle::subscribe`]).
pub struct Subscription {
    rx: Receiver<State>,
    capacity: usize,
    lossless: bool,
    dropped: Arc<AtomicU64>,
}

impl std::fmt::Debug for Subscription {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Subscription")
            .field("capacity", &self.capacity)
            .field("lossless", &self.lossless)
            .field("dropped", &self.dropped())
            .finish()
    }
}

impl Subscription {
    /// Waits for the next state; `None` when the tracker has ended and the queue is empty.
    pub fn recv(&self) -> Option<State> {
        self.rx.recv().ok()
    }

    /// Waits at most `timeout` for the next state.
    ///
    /// # Errors
    /// [`RecvError::Timeout`] or [`RecvError::Ended`].
    pub fn recv_timeout(&self, timeout: Duration) -> Result<State, RecvError> {
        self.rx.recv_timeout(timeout).map_err(|e| match e {
            RecvTimeoutError::Timeout => RecvError::Timeout,
            RecvTimeoutError::Disconnected => RecvError::Ended,
        })
    }

    /// The next state if one is queued.
    pub fn try_recv(&self) -> Option<State> {
        self.rx.try_recv().ok()
    }

    /// States dropped from this queue because it was full.
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }
}

enum Item {
    Frame(Frame),
    Skipped { path: PathBuf, reason: String },
}

/// Capture's end of the one-slot mailbox to processing.
struct Mailbox {
    tx: Sender<Item>,
    /// For a live source: takes back the item a newer one replaces.
    oldest: Option<Receiver<Item>>,
}

impl Mailbox {
    fn put(&self, mut item: Item, stop: &AtomicBool, counters: &Counters) {
        let Some(oldest) = &self.oldest else {
            // Every frame: wait for processing, looking at `stop` now and then.
            loop {
                match self.tx.send_timeout(item, Duration::from_millis(50)) {
                    Err(SendTimeoutError::Timeout(i)) if !stop.load(Ordering::SeqCst) => item = i,
                    _ => return,
                }
            }
        };
        loop {
            match self.tx.try_send(item) {
                Err(TrySendError::Full(i)) => {
                    item = i;
                    if let Ok(Item::Frame(_)) = oldest.try_recv() {
                        counters.dropped.fetch_add(1, Ordering::Relaxed);
                    }
                }
                _ => return,
            }
        }
    }
}

struct Shared {
    config: TrackerConfig,
    // Kept a Mutex+Condvar: the newest state wins and any number of readers wait on it with
    // a timeout and their own cursor, which no channel offers.
    latest: Mutex<Option<State>>,
    latest_cond: Condvar,
    subs: Mutex<Vec<Arc<SubSender>>>,
    stop: AtomicBool,
    finished: AtomicBool,
    failure: Mutex<Option<String>>,
    counters: Counters,
    /// The source processes every frame (set by capture once the source is made).
    lossless: AtomicBool,
}

impl Shared {
    /// Publishes a state built from the previous one (under the latest lock, so sequence
    /// numbers are in publication order).
    fn publish(&self, build: impl FnOnce(Option<&State>, u64) -> State) {
        let state = {
            let mut latest = lock(&self.latest);
            let seq = latest.as_ref().map_or(1, |s| s.seq + 1);
            let state = build(latest.as_ref(), seq);
            *latest = Some(state.clone());
            self.latest_cond.notify_all();
            state
        };
        self.counters.published.fetch_add(1, Ordering::Relaxed);
        let subs: Vec<Arc<SubSender>> = lock(&self.subs).clone();
        let mut gone = Vec::new();
        for (i, q) in subs.iter().enumerate() {
            if !q.push(&state, &self.stop, &self.counters) {
                gone.push(Arc::as_ptr(&subs[i]));
            }
        }
        if !gone.is_empty() {
            lock(&self.subs).retain(|q| !gone.contains(&Arc::as_ptr(q)));
        }
    }

    /// Sleeps `d` unless the tracker is stopped first (its stop drops the sender of
    /// `stopped`); false when stopped.
    fn sleep(&self, stopped: &Receiver<()>, d: Duration) -> bool {
        !self.stop.load(Ordering::SeqCst)
            && stopped.recv_timeout(d) == Err(RecvTimeoutError::Timeout)
    }

    fn finish(&self) {
        self.finished.store(true, Ordering::SeqCst);
        {
            let _g = lock(&self.latest);
            self.latest_cond.notify_all();
        }
        // Dropping the senders ends each subscription once its queue is read.
        lock(&self.subs).clear();
    }
}

/// A cheap, cloneable, `Send` view of a running tracker for consumers in other threads (the
/// server): latest state, waiting, subscriptions.
#[derive(Clone)]
pub struct TrackerHandle {
    shared: Arc<Shared>,
}

impl std::fmt::Debug for TrackerHandle {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TrackerHandle")
            .field("stats", &self.stats())
            .finish()
    }
}

impl TrackerHandle {
    /// The latest state with ages recomputed now (a pose is never fresher than it is).
    pub fn latest(&self) -> Option<State> {
        let now = Instant::now();
        lock(&self.shared.latest)
            .as_ref()
            .map(|s| s.refreshed(now, self.shared.config.stale_after))
    }

    /// Waits at most `timeout` for a state newer than `*cursor` (a `seq`; start at 0), and
    /// moves the cursor to it. `None` on timeout or when the tracker has finished.
    pub fn next(&self, cursor: &mut u64, timeout: Duration) -> Option<State> {
        let deadline = Instant::now() + timeout;
        let mut g = lock(&self.shared.latest);
        loop {
            if let Some(s) = g.as_ref().filter(|s| s.seq > *cursor) {
                *cursor = s.seq;
                return Some(s.refreshed(Instant::now(), self.shared.config.stale_after));
            }
            if self.shared.finished.load(Ordering::SeqCst) {
                return None;
            }
            let now = Instant::now();
            if now >= deadline {
                return None;
            }
            g = wait_timeout(&self.shared.latest_cond, g, deadline - now);
        }
    }

    /// A queue of every state published from now on, holding at most `capacity` states,
    /// clamped to 1..=[`MAX_SUBSCRIBER_CAPACITY`] (the slots are allocated up front); when the
    /// consumer falls behind, the oldest queued states are dropped and counted.
    pub fn subscribe(&self, capacity: usize) -> Subscription {
        self.add_subscription(capacity.clamp(1, MAX_SUBSCRIBER_CAPACITY), false)
    }

    /// A queue that never drops: processing waits while it is full. Only for consumers that
    /// must see every state and keep up (printing the states of an image folder).
    pub fn subscribe_all(&self) -> Subscription {
        self.add_subscription(DEFAULT_SUBSCRIBER_CAPACITY, true)
    }

    fn add_subscription(&self, capacity: usize, lossless: bool) -> Subscription {
        let (tx, rx) = bounded(capacity);
        let dropped = Arc::new(AtomicU64::new(0));
        let sender = SubSender {
            tx,
            oldest: (!lossless).then(|| rx.clone()),
            dropped: Arc::downgrade(&dropped),
        };
        let mut subs = lock(&self.shared.subs);
        // Under the lock `finish` clears: made after the end, the subscription is ended.
        if !self.shared.finished.load(Ordering::SeqCst) {
            subs.push(Arc::new(sender));
        }
        drop(subs);
        Subscription {
            rx,
            capacity,
            lossless,
            dropped,
        }
    }

    /// Counters so far.
    pub fn stats(&self) -> TrackerStats {
        let c = &self.shared.counters;
        let l = |a: &AtomicU64| a.load(Ordering::Relaxed);
        TrackerStats {
            captured: l(&c.captured),
            processed: l(&c.processed),
            dropped: l(&c.dropped),
            skipped: l(&c.skipped),
            source_errors: l(&c.source_errors),
            published: l(&c.published),
            subscriber_dropped: l(&c.subscriber_dropped),
        }
    }

    /// True once the source has ended (or failed, or the tracker was stopped) and the last
    /// frame is processed.
    pub fn is_finished(&self) -> bool {
        self.shared.finished.load(Ordering::SeqCst)
    }

    /// The source's fatal error, if it failed for good.
    pub fn failure(&self) -> Option<String> {
        lock(&self.shared.failure).clone()
    }

    /// The configuration.
    pub fn config(&self) -> &TrackerConfig {
        &self.shared.config
    }
}

/// The running tracker: owns the capture and processing threads. Dropping it stops and joins
/// them.
///
/// Tracking a robot through a folder of recorded frames (the webcam of the `camera` feature
/// is another [`FrameSource`]):
///
/// ```
/// use overcam::aruco::{Detector, DetectorParameters, Dictionary};
/// use overcam::localize::{ImageFolder, Localizer, LocalizerConfig, RobotSpec};
/// use overcam::localize::{Tracker, TrackerConfig};
/// use overcam::pose::MarkerLengths;
/// use overcam::{CameraModel, Distortion, Intrinsics};
///
/// # fn main() -> Result<(), Box<dyn std::error::Error>> {
/// # let dir = tempfile::tempdir()?;
/// # let dict = Dictionary::predefined("4x4_50")?;
/// # for (i, robot_x) in [90, 100].into_iter().enumerate() {
/// #     let mut img = image::GrayImage::from_pixel(160, 120, image::Luma([255]));
/// #     for (id, x) in [(0, 20), (1, robot_x)] {
/// #         let marker = overcam::aruco::marker_image(dict, id, 40, 1)?;
/// #         image::imageops::replace(&mut img, &marker, x, 40);
/// #     }
/// #     img.save(dir.path().join(format!("{i}.png")))?;
/// # }
/// # let frames = dir.path();
/// let camera = CameraModel::new(
///     Intrinsics::new(300.0, 300.0, 79.5, 59.5, 0.0)?,
///     Distortion::from_coeffs(&[0.0; 5])?,
/// )?;
/// let dictionary = Dictionary::predefined("4x4_50")?.clone();
/// let detector = Detector::new(dictionary, DetectorParameters::default())?;
/// // World marker 0 on the floor, robot marker 1 at floor height, both 5 cm across.
/// let robots = vec![RobotSpec::new(1, 0.0)];
/// let config = LocalizerConfig::new(0, robots, MarkerLengths::uniform(0.05)?);
/// let localizer = Localizer::new(camera, detector, config)?;
///
/// let mut tracker = Tracker::new(TrackerConfig::default());
/// let states = tracker.subscribe_all(); // before `run`, so that no state is missed
/// tracker.run(ImageFolder::open(frames, None)?, localizer)?;
/// let mut seen = 0;
/// while let Some(state) = states.recv() {
///     if let Some(robot) = state.robot(1).filter(|r| r.seen) {
///         println!("frame {}: x {:.3} m, y {:.3} m", state.frame, robot.pose.x, robot.pose.y);
///         seen += 1;
///     }
/// }
/// tracker.wait();
/// assert_eq!(seen, 2);
/// # Ok(())
/// # }
/// ```
pub struct Tracker {
    handle: TrackerHandle,
    threads: Vec<JoinHandle<()>>,
    started: bool,
    /// Dropped by [`Tracker::stop`] to wake capture from a retry pause.
    stop_signal: Option<Sender<()>>,
}

impl std::fmt::Debug for Tracker {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Tracker")
            .field("stats", &self.handle.stats())
            .finish()
    }
}

impl std::ops::Deref for Tracker {
    type Target = TrackerHandle;
    fn deref(&self) -> &TrackerHandle {
        &self.handle
    }
}

impl Tracker {
    /// A tracker that is not running yet: subscribe first (so no state is missed), then
    /// [`Tracker::run`].
    pub fn new(config: TrackerConfig) -> Self {
        let shared = Arc::new(Shared {
            config,
            latest: Mutex::new(None),
            latest_cond: Condvar::new(),
            subs: Mutex::new(Vec::new()),
            stop: AtomicBool::new(false),
            finished: AtomicBool::new(false),
            failure: Mutex::new(None),
            counters: Counters::default(),
            lossless: AtomicBool::new(false),
        });
        Self {
            handle: TrackerHandle { shared },
            threads: Vec::new(),
            started: false,
            stop_signal: None,
        }
    }

    /// Starts tracking frames from `source` (moved into the capture thread).
    ///
    /// # Errors
    /// The operating system refused to start a thread.
    pub fn start<S>(source: S, localizer: Localizer, config: TrackerConfig) -> std::io::Result<Self>
    where
        S: FrameSource + Send + 'static,
    {
        let mut t = Self::new(config);
        t.run(source, localizer)?;
        Ok(t)
    }

    /// Runs a tracker made with [`Tracker::new`] on `source`.
    ///
    /// # Errors
    /// Already started, or the operating system refused to start a thread.
    pub fn run<S>(&mut self, source: S, localizer: Localizer) -> std::io::Result<()>
    where
        S: FrameSource + Send + 'static,
    {
        self.run_with(move || Ok(source), localizer)
    }

    /// Runs on the source `make_source` builds inside the capture thread (for sources that
    /// cannot move between threads, such as nokhwa's camera). A failure of `make_source` is
    /// fatal ([`TrackerHandle::failure`]).
    ///
    /// # Errors
    /// Already started, or the operating system refused to start a thread.
    pub fn run_with<F, S>(&mut self, make_source: F, localizer: Localizer) -> std::io::Result<()>
    where
        F: FnOnce() -> Result<S, SourceError> + Send + 'static,
        S: FrameSource + 'static,
    {
        if self.started {
            return Err(std::io::Error::other("the tracker is already running"));
        }
        self.started = true;
        let shared = self.handle.shared.clone();
        let (stop_tx, stopped) = bounded(0);
        self.stop_signal = Some(stop_tx);
        let (tx, rx) = bounded(1);
        let oldest = rx.clone();
        let s = shared.clone();
        let capture = std::thread::Builder::new()
            .name("overcam-capture".into())
            .spawn(move || capture_loop(&s, make_source, tx, oldest, &stopped));
        let capture = match capture {
            Ok(c) => c,
            Err(e) => {
                shared.finish();
                return Err(e);
            }
        };
        let s = shared.clone();
        let process = std::thread::Builder::new()
            .name("overcam-process".into())
            .spawn(move || process_loop(&s, localizer, &rx));
        match process {
            Ok(p) => {
                self.threads = vec![capture, p];
                Ok(())
            }
            Err(e) => {
                shared.stop.store(true, Ordering::SeqCst);
                self.stop_signal = None;
                let _ = capture.join();
                shared.finish();
                Err(e)
            }
        }
    }

    /// A handle for other threads.
    pub fn handle(&self) -> TrackerHandle {
        self.handle.clone()
    }

    /// Waits until the source has ended and every captured frame is processed.
    pub fn wait(&mut self) {
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }

    /// Stops capture and processing and joins both threads (a frame being processed is
    /// finished first; a source blocked in a read is waited for).
    pub fn stop(&mut self) {
        let shared = self.handle.shared.clone();
        shared.stop.store(true, Ordering::SeqCst);
        self.stop_signal = None;
        self.wait();
        shared.finish();
    }
}

impl Drop for Tracker {
    fn drop(&mut self) {
        self.stop();
    }
}

/// Reads `make_source`'s frames into the mailbox `tx` (`oldest`: its receiving end, for
/// replacing a frame processing has not taken); dropping `tx` on return ends processing.
fn capture_loop<F, S>(
    shared: &Shared,
    make_source: F,
    tx: Sender<Item>,
    oldest: Receiver<Item>,
    stopped: &Receiver<()>,
) where
    F: FnOnce() -> Result<S, SourceError>,
    S: FrameSource,
{
    let c = &shared.counters;
    let mut source = match make_source() {
        Ok(s) => s,
        Err(e) => {
            fail(shared, e.to_string());
            return;
        }
    };
    let lossless = source.every_frame();
    shared.lossless.store(lossless, Ordering::SeqCst);
    let mailbox = Mailbox {
        tx,
        oldest: (!lossless).then_some(oldest),
    };
    let mut backoff = shared.config.backoff_initial;
    let mut attempt = 0u32;
    while !shared.stop.load(Ordering::SeqCst) {
        match source.next_frame() {
            Ok(Some(frame)) => {
                c.captured.fetch_add(1, Ordering::Relaxed);
                attempt = 0;
                backoff = shared.config.backoff_initial;
                mailbox.put(Item::Frame(frame), &shared.stop, c);
            }
            Ok(None) => break,
            Err(SourceError::Skipped { path, reason }) => {
                c.skipped.fetch_add(1, Ordering::Relaxed);
                mailbox.put(Item::Skipped { path, reason }, &shared.stop, c);
            }
            Err(e) if e.is_retryable() => {
                c.source_errors.fetch_add(1, Ordering::Relaxed);
                attempt = attempt.saturating_add(1);
                let retry_in = backoff;
                let reason = e.to_string();
                let stale_after = shared.config.stale_after;
                shared.publish(|prev, seq| {
                    let mut s = prev.map_or_else(
                        || empty_state(seq),
                        |p| p.refreshed(Instant::now(), stale_after),
                    );
                    s.seq = seq;
                    s.status = Status::Retrying {
                        reason,
                        attempt,
                        retry_in,
                    };
                    s
                });
                if !shared.sleep(stopped, retry_in) {
                    break;
                }
                backoff = (backoff * 2).min(shared.config.backoff_max);
            }
            Err(e) => {
                c.source_errors.fetch_add(1, Ordering::Relaxed);
                fail(shared, e.to_string());
                break;
            }
        }
    }
}

fn fail(shared: &Shared, reason: String) {
    *lock(&shared.failure) = Some(reason.clone());
    let stale_after = shared.config.stale_after;
    shared.publish(|prev, seq| {
        let mut s = prev.map_or_else(
            || empty_state(seq),
            |p| p.refreshed(Instant::now(), stale_after),
        );
        s.seq = seq;
        s.status = Status::Failed { reason };
        s
    });
}

fn empty_state(seq: u64) -> State {
    State {
        seq,
        frame: 0,
        t_s: 0.0,
        captured_at: Instant::now(),
        latency_ms: 0.0,
        image: None,
        world_visible: false,
        world_jump: WorldJump::None,
        floor_rejected: Vec::new(),
        robots: Vec::new(),
        smoothed: false,
        status: Status::Ok,
    }
}

/// One robot's memory between frames.
struct Track {
    id: u32,
    last: Option<RobotState>,
    filter: Option<CvFilter>,
}

fn process_loop(shared: &Shared, mut localizer: Localizer, mailbox: &Receiver<Item>) {
    let c = &shared.counters;
    let smoothing = shared.config.smoothing;
    // Tracks are made on a robot's first sighting (only the localizer's documented output
    // is used), kept sorted by marker id.
    let mut tracks: Vec<Track> = Vec::new();
    while let Ok(item) = mailbox.recv() {
        if shared.stop.load(Ordering::SeqCst) {
            break;
        }
        match item {
            Item::Frame(frame) => {
                let lossless = shared.lossless.load(Ordering::SeqCst);
                let (world_visible, world_jump, floor_rejected, status, seen) =
                    match localizer.process(&frame.image) {
                        Ok(est) => (
                            est.world_visible(),
                            est.world_jump,
                            est.floor_markers_rejected,
                            Status::Ok,
                            est.robots,
                        ),
                        Err(e) => (
                            false,
                            WorldJump::None,
                            Vec::new(),
                            Status::FrameError {
                                reason: e.to_string(),
                            },
                            Vec::new(),
                        ),
                    };
                c.processed.fetch_add(1, Ordering::Relaxed);
                for est in &seen {
                    if let Err(at) = tracks.binary_search_by_key(&est.id, |t| t.id) {
                        tracks.insert(
                            at,
                            Track {
                                id: est.id,
                                last: None,
                                filter: None,
                            },
                        );
                    }
                }
                for track in &mut tracks {
                    let truth = frame
                        .truth
                        .as_ref()
                        .and_then(|t| t.iter().find(|(id, _)| *id == track.id))
                        .map(|&(_, p)| p);
                    let est = seen.iter().find(|r| r.id == track.id);
                    match est {
                        Some(est) => {
                            let mut pose = est.pose;
                            let mut covariance = est.covariance;
                            if let Some(params) = &smoothing {
                                let filter = track.filter.get_or_insert_with(CvFilter::default);
                                let (p, cov) = filter.update(
                                    params,
                                    frame.t_s,
                                    est.pose.pose2(),
                                    est.covariance,
                                );
                                pose.x = p.x;
                                pose.y = p.y;
                                pose.yaw = p.yaw;
                                covariance = Some(cov);
                            }
                            track.last = Some(RobotState {
                                id: track.id,
                                pose,
                                covariance,
                                seen: true,
                                last_seen_frame: frame.index,
                                last_seen_at: frame.captured_at,
                                age_ms: 0.0,
                                stale: false,
                                truth,
                            });
                        }
                        None => {
                            if let Some(last) = &mut track.last {
                                last.seen = false;
                                last.truth = truth;
                            }
                        }
                    }
                }
                let robots: Vec<RobotState> =
                    tracks.iter().filter_map(|t| t.last.clone()).collect();
                let stale_after = shared.config.stale_after;
                shared.publish(|_, seq| {
                    let now = Instant::now();
                    let s = State {
                        seq,
                        frame: frame.index,
                        t_s: frame.t_s,
                        captured_at: frame.captured_at,
                        latency_ms: now
                            .saturating_duration_since(frame.captured_at)
                            .as_secs_f64()
                            * 1e3,
                        image: frame.path.clone(),
                        world_visible,
                        world_jump,
                        floor_rejected,
                        robots,
                        smoothed: smoothing.is_some(),
                        status,
                    };
                    // A recorded source (every frame processed) is not real time: ages are
                    // measured to the frame itself, so queueing does not make a pose stale.
                    let reference = if lossless { frame.captured_at } else { now };
                    s.refreshed(reference, stale_after)
                });
            }
            Item::Skipped { path, reason } => {
                let stale_after = shared.config.stale_after;
                shared.publish(|prev, seq| {
                    let mut s = prev.map_or_else(
                        || empty_state(seq),
                        |p| p.refreshed(Instant::now(), stale_after),
                    );
                    s.seq = seq;
                    s.status = Status::Skipped { path, reason };
                    s
                });
            }
        }
    }
    shared.finish();
}

/// A constant-velocity Kalman filter on x, y and yaw (three independent position/velocity
/// pairs; yaw innovations wrapped to (−π, π]).
#[derive(Debug, Clone, Default)]
struct CvFilter {
    state: Option<CvState>,
}

#[derive(Debug, Clone)]
struct CvState {
    t_s: f64,
    axes: [Axis; 3],
}

/// One position/velocity pair: value, rate and their 2x2 covariance.
#[derive(Debug, Clone, Copy)]
struct Axis {
    p: f64,
    v: f64,
    cov: [[f64; 2]; 2],
}

impl Axis {
    fn new(p: f64, var: f64) -> Self {
        Self {
            p,
            v: 0.0,
            cov: [[var, 0.0], [0.0, 1.0]],
        }
    }

    fn predict(&mut self, dt: f64, q: f64) {
        self.p += self.v * dt;
        let [[a, b], [_, d]] = self.cov;
        let (dt2, dt3, dt4) = (dt * dt, dt * dt * dt, dt * dt * dt * dt);
        let a2 = a + 2.0 * dt * b + dt2 * d + q * dt4 / 4.0;
        let b2 = b + dt * d + q * dt3 / 2.0;
        let d2 = d + q * dt2;
        self.cov = [[a2, b2], [b2, d2]];
    }

    fn update(&mut self, innovation: f64, r: f64) {
        let [[a, b], [_, d]] = self.cov;
        let s = a + r;
        let (k0, k1) = (a / s, b / s);
        self.p += k0 * innovation;
        self.v += k1 * innovation;
        self.cov = [
            [(1.0 - k0) * a, (1.0 - k0) * b],
            [(1.0 - k0) * b, d - k1 * b],
        ];
    }
}

impl CvFilter {
    fn update(
        &mut self,
        params: &Smoothing,
        t_s: f64,
        z: Pose2,
        meas_cov: Option<Matrix3<f64>>,
    ) -> (Pose2, Matrix3<f64>) {
        let var = |i: usize, default: f64| {
            meas_cov
                .map(|c| c[(i, i)])
                .filter(|v| v.is_finite() && *v > 0.0)
                .unwrap_or(default * default)
        };
        let r = [
            var(0, params.position_sigma_m),
            var(1, params.position_sigma_m),
            var(2, params.yaw_sigma_rad),
        ];
        let q = [
            params.accel_sigma_mps2.powi(2),
            params.accel_sigma_mps2.powi(2),
            params.yaw_accel_sigma_radps2.powi(2),
        ];
        let zs = [z.x, z.y, z.yaw];
        let restart = match &self.state {
            None => true,
            Some(s) => {
                let dt = t_s - s.t_s;
                !(dt.is_finite() && dt >= 0.0 && dt <= params.reset_after_s)
            }
        };
        if restart {
            self.state = Some(CvState {
                t_s,
                axes: [0, 1, 2].map(|i| Axis::new(zs[i], r[i])),
            });
        } else if let Some(s) = &mut self.state {
            let dt = t_s - s.t_s;
            s.t_s = t_s;
            for i in 0..3 {
                s.axes[i].predict(dt, q[i]);
                let mut innovation = zs[i] - s.axes[i].p;
                if i == 2 {
                    innovation = super::odometry::wrap_angle(innovation);
                }
                s.axes[i].update(innovation, r[i]);
            }
            s.axes[2].p = super::odometry::wrap_angle(s.axes[2].p);
        }
        let Some(s) = &self.state else {
            return (z, Matrix3::from_diagonal(&r.into()));
        };
        let out = Pose2::new(s.axes[0].p, s.axes[1].p, s.axes[2].p);
        let cov = Matrix3::from_diagonal(&nalgebra::Vector3::new(
            s.axes[0].cov[0][0],
            s.axes[1].cov[0][0],
            s.axes[2].cov[0][0],
        ));
        (out, cov)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::aruco::{marker_image, Detector, DetectorParameters, Dictionary};
    use crate::camera::{CameraModel, Distortion, Intrinsics};
    use crate::localize::{LocalizerConfig, RobotSpec};
    use crate::pose::MarkerLengths;
    use image::GrayImage;
    use std::collections::VecDeque;
    use std::sync::atomic::AtomicUsize;

    fn localizer() -> Localizer {
        let camera = CameraModel::new(
            Intrinsics::new(300.0, 300.0, 79.5, 59.5, 0.0).unwrap(),
            Distortion::from_coeffs(&[0.0; 5]).unwrap(),
        )
        .unwrap();
        let detector = Detector::new(
            Dictionary::predefined("4x4_50").unwrap().clone(),
            DetectorParameters::default(),
        )
        .unwrap();
        let config = LocalizerConfig::new(
            0,
            vec![RobotSpec::new(1, 0.0)],
            MarkerLengths::uniform(0.05).unwrap(),
        );
        Localizer::new(camera, detector, config).unwrap()
    }

    /// World marker 0 and robot marker 1 side by side on a white 160x120 frame.
    fn scene() -> GrayImage {
        let dict = Dictionary::predefined("4x4_50").unwrap();
        let mut img = GrayImage::from_pixel(160, 120, image::Luma([255]));
        for (id, x0) in [(0u32, 20i64), (1, 90)] {
            let m = marker_image(dict, id as usize, 40, 1).unwrap();
            image::imageops::replace(&mut img, &m, x0, 40);
        }
        img
    }

    fn frame(index: u64, image: GrayImage) -> Frame {
        Frame {
            index,
            captured_at: Instant::now(),
            t_s: index as f64 / 30.0,
            image,
            path: None,
            truth: None,
        }
    }

    /// A scripted source: each step is a frame, an error, or a pause; ends after the script.
    struct Scripted {
        steps: VecDeque<Step>,
        index: u64,
        every: bool,
        calls: Arc<AtomicUsize>,
        call_times: Arc<Mutex<Vec<Instant>>>,
    }

    enum Step {
        Frame(GrayImage),
        DeviceError,
        Sleep(Duration),
    }

    impl FrameSource for Scripted {
        fn next_frame(&mut self) -> Result<Option<Frame>, SourceError> {
            self.calls.fetch_add(1, Ordering::SeqCst);
            lock(&self.call_times).push(Instant::now());
            loop {
                match self.steps.pop_front() {
                    None => return Ok(None),
                    Some(Step::Sleep(d)) => std::thread::sleep(d),
                    Some(Step::DeviceError) => {
                        return Err(SourceError::Device {
                            reason: "unplugged".into(),
                        })
                    }
                    Some(Step::Frame(img)) => {
                        let f = frame(self.index, img);
                        self.index += 1;
                        return Ok(Some(f));
                    }
                }
            }
        }
        fn every_frame(&self) -> bool {
            self.every
        }
    }

    fn scripted(steps: Vec<Step>, every: bool) -> (Scripted, Arc<Mutex<Vec<Instant>>>) {
        let times = Arc::new(Mutex::new(Vec::new()));
        (
            Scripted {
                steps: steps.into(),
                index: 0,
                every,
                calls: Arc::new(AtomicUsize::new(0)),
                call_times: times.clone(),
            },
            times,
        )
    }

    /// A localizer slowed down by a large blank frame? No: slow processing is simulated by a
    /// source that delivers frames far faster than the detector handles a 2000x2000 image.
    #[test]
    fn live_source_drops_frames_when_processing_is_slower_and_counts_them() {
        let big = GrayImage::from_pixel(1600, 1600, image::Luma([128]));
        let steps = (0..40).map(|_| Step::Frame(big.clone())).collect();
        let (src, _) = scripted(steps, false);
        let mut t = Tracker::start(src, localizer(), TrackerConfig::default()).unwrap();
        t.wait();
        let s = t.stats();
        assert_eq!(s.captured, 40);
        assert!(s.dropped > 0, "{s:?}");
        assert_eq!(s.processed + s.dropped, s.captured, "{s:?}");
        // The last frame is always processed (it is the newest).
        assert_eq!(t.latest().unwrap().frame, 39);
    }

    /// The line names the floor markers a frame left out of its world, and only when there are
    /// some, so a user sees a covered marker without every other line growing.
    #[test]
    fn floor_markers_left_out_are_named_in_the_line_only_when_there_are_some() {
        let mut state = empty_state(7);
        assert!(state.to_json().get("floor_rejected").is_none());
        state.floor_rejected = vec![13, 18];
        assert_eq!(state.to_json()["floor_rejected"], json!([13, 18]));
    }

    #[test]
    fn every_frame_source_processes_all_frames_in_order() {
        let steps = (0..12).map(|_| Step::Frame(scene())).collect();
        let (src, _) = scripted(steps, true);
        let mut t = Tracker::new(TrackerConfig::default());
        let sub = t.subscribe_all();
        t.run(src, localizer()).unwrap();
        let mut frames = Vec::new();
        while let Some(s) = sub.recv() {
            frames.push(s.frame);
            assert!(s.world_visible);
            let r = s.robot(1).unwrap();
            assert!(r.seen && !r.stale);
            assert_eq!(r.age_ms, 0.0, "measured to its own frame");
        }
        t.wait();
        assert_eq!(frames, (0..12).collect::<Vec<_>>());
        assert_eq!(t.stats().dropped, 0);
    }

    #[test]
    fn a_pose_not_refreshed_goes_stale() {
        let (src, _) = scripted(vec![Step::Frame(scene())], true);
        let config = TrackerConfig {
            stale_after: Duration::from_millis(30),
            ..TrackerConfig::default()
        };
        let mut t = Tracker::start(src, localizer(), config).unwrap();
        t.wait();
        let first = t.latest().unwrap();
        let r = first.robot(1).unwrap();
        assert!(r.seen);
        std::thread::sleep(Duration::from_millis(60));
        let later = t.latest().unwrap();
        let r = later.robot(1).unwrap();
        assert!(r.stale, "{r:?}");
        assert!(r.age_ms >= 60.0);
        assert_eq!(later.to_json()["robots"][0]["stale"], json!(true));
    }

    #[test]
    fn a_robot_missing_from_a_frame_keeps_its_last_pose_marked_unseen() {
        let blank_world = {
            let mut img = GrayImage::from_pixel(160, 120, image::Luma([255]));
            let dict = Dictionary::predefined("4x4_50").unwrap();
            let m = marker_image(dict, 0, 40, 1).unwrap();
            image::imageops::replace(&mut img, &m, 20, 40);
            img
        };
        let (src, _) = scripted(vec![Step::Frame(scene()), Step::Frame(blank_world)], true);
        let mut t = Tracker::new(TrackerConfig::default());
        let sub = t.subscribe_all();
        t.run(src, localizer()).unwrap();
        let a = sub.recv().unwrap();
        let b = sub.recv().unwrap();
        t.wait();
        let (ra, rb) = (a.robot(1).unwrap(), b.robot(1).unwrap());
        assert!(ra.seen && !rb.seen);
        assert_eq!(rb.last_seen_frame, 0);
        assert_eq!(ra.pose, rb.pose);
        assert!(rb.age_ms >= ra.age_ms);
    }

    #[test]
    fn a_failing_source_is_retried_with_growing_capped_backoff_and_resumes() {
        let steps = vec![
            Step::Frame(scene()),
            Step::DeviceError,
            Step::DeviceError,
            Step::DeviceError,
            Step::DeviceError,
            Step::Frame(scene()),
        ];
        let (src, times) = scripted(steps, true);
        let config = TrackerConfig {
            backoff_initial: Duration::from_millis(20),
            backoff_max: Duration::from_millis(50),
            ..TrackerConfig::default()
        };
        let mut t = Tracker::new(config);
        let sub = t.subscribe_all();
        t.run(src, localizer()).unwrap();
        let mut statuses = Vec::new();
        while let Some(s) = sub.recv() {
            statuses.push(s.status.clone());
        }
        t.wait();
        let retries: Vec<(u32, Duration)> = statuses
            .iter()
            .filter_map(|s| match s {
                Status::Retrying {
                    attempt, retry_in, ..
                } => Some((*attempt, *retry_in)),
                _ => None,
            })
            .collect();
        let ms = Duration::from_millis;
        assert_eq!(
            retries,
            [(1, ms(20)), (2, ms(40)), (3, ms(50)), (4, ms(50))]
        );
        // Error notices come from the capture thread, so they may overtake the state of the
        // frame before them; the frame after the errors comes last.
        assert_eq!(statuses.iter().filter(|s| **s == Status::Ok).count(), 2);
        assert_eq!(statuses.last(), Some(&Status::Ok), "resumed: {statuses:?}");
        assert_eq!(t.stats().source_errors, 4);
        // The pauses between calls are at least the backoff.
        let times = lock(&times).clone();
        for (k, want) in [(2, 20), (3, 40), (4, 50), (5, 50)] {
            let gap = times[k] - times[k - 1];
            assert!(gap >= ms(want), "call {k}: {gap:?} < {want} ms");
        }
        assert_eq!(t.latest().unwrap().frame, 1);
    }

    #[test]
    fn next_blocks_until_a_newer_state_and_times_out() {
        let steps = vec![
            Step::Frame(scene()),
            Step::Sleep(Duration::from_millis(150)),
            Step::Frame(scene()),
        ];
        let (src, _) = scripted(steps, false);
        let mut t = Tracker::start(src, localizer(), TrackerConfig::default()).unwrap();
        let mut cursor = 0;
        let a = t.next(&mut cursor, Duration::from_secs(10)).unwrap();
        assert_eq!((a.frame, cursor), (0, a.seq));
        // Nothing newer within 20 ms (the source sleeps 150 ms).
        assert!(t.next(&mut cursor, Duration::from_millis(20)).is_none());
        let started = Instant::now();
        let b = t.next(&mut cursor, Duration::from_secs(10)).unwrap();
        assert_eq!(b.frame, 1);
        assert!(started.elapsed() >= Duration::from_millis(50));
        t.wait();
        assert!(t.next(&mut cursor, Duration::from_secs(10)).is_none());
    }

    #[test]
    fn a_slow_subscriber_loses_old_states_without_slowing_the_tracker() {
        let steps = (0..30).map(|_| Step::Frame(scene())).collect();
        let (src, _) = scripted(steps, true);
        let mut t = Tracker::new(TrackerConfig::default());
        let slow = t.subscribe(4);
        t.run(src, localizer()).unwrap();
        t.wait();
        assert_eq!(t.stats().processed, 30);
        let mut kept = Vec::new();
        while let Some(s) = slow.try_recv() {
            kept.push(s.frame);
        }
        assert_eq!(kept, [26, 27, 28, 29]);
        assert_eq!(slow.dropped(), 26);
        assert_eq!(t.stats().subscriber_dropped, 26);
    }

    #[test]
    fn an_absurd_queue_capacity_is_clamped_not_fatal() {
        let steps = (0..3).map(|_| Step::Frame(scene())).collect();
        let (src, _) = scripted(steps, true);
        let mut t = Tracker::new(TrackerConfig::default());
        let huge = t.subscribe(usize::MAX);
        t.run(src, localizer()).unwrap();
        t.wait();
        let mut kept = 0;
        while huge.try_recv().is_some() {
            kept += 1;
        }
        assert_eq!((kept, huge.dropped()), (3, 0));
    }

    #[test]
    fn stop_joins_promptly_while_retrying() {
        let steps = (0..4).map(|_| Step::DeviceError).collect();
        let (src, _) = scripted(steps, false);
        let config = TrackerConfig {
            backoff_initial: Duration::from_secs(30),
            ..TrackerConfig::default()
        };
        let mut t = Tracker::start(src, localizer(), config).unwrap();
        let mut cursor = 0;
        let s = t.next(&mut cursor, Duration::from_secs(10)).unwrap();
        assert!(matches!(s.status, Status::Retrying { attempt: 1, .. }));
        let started = Instant::now();
        t.stop();
        assert!(started.elapsed() < Duration::from_secs(5));
        assert!(t.is_finished());
    }

    #[test]
    fn a_fatal_source_error_is_reported() {
        let mut t = Tracker::new(TrackerConfig::default());
        t.run_with(
            || -> Result<Scripted, SourceError> {
                Err(SourceError::Fatal {
                    reason: "no such camera".into(),
                })
            },
            localizer(),
        )
        .unwrap();
        t.wait();
        assert_eq!(t.failure().as_deref(), Some("no such camera"));
        assert!(matches!(t.latest().unwrap().status, Status::Failed { .. }));
    }

    #[test]
    fn smoothing_follows_a_constant_velocity_and_reduces_noise() {
        let params = Smoothing::default();
        let mut f = CvFilter::default();
        let mut seed = 12345u64;
        let mut noise = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 0.006
        };
        let (mut raw_err, mut filt_err) = (0.0, 0.0);
        for i in 0..300 {
            let t = i as f64 / 30.0;
            let truth = Pose2::new(0.1 * t, -0.05 * t, 0.2 * t - 1.0);
            let z = Pose2::new(truth.x + noise(), truth.y + noise(), truth.yaw + noise());
            let (p, cov) = f.update(&params, t, z, None);
            assert!(cov[(0, 0)] > 0.0);
            if i >= 60 {
                raw_err += (z.x - truth.x).powi(2);
                filt_err += (p.x - truth.x).powi(2);
            }
        }
        assert!(filt_err < 0.5 * raw_err, "{filt_err} vs {raw_err}");
    }

    #[test]
    fn smoothed_yaw_wraps_across_pi() {
        let params = Smoothing::default();
        let mut f = CvFilter::default();
        let mut last = 0.0;
        for i in 0..60 {
            let t = i as f64 / 30.0;
            let yaw = crate::localize::odometry::wrap_angle(3.0 + 0.5 * t);
            let (p, _) = f.update(&params, t, Pose2::new(0.0, 0.0, yaw), None);
            assert!(p.yaw.abs() <= std::f64::consts::PI);
            last = crate::localize::odometry::wrap_angle(p.yaw - yaw);
        }
        assert!(last.abs() < 0.02, "{last}");
    }
}
