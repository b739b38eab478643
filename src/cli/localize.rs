//! `overcam localize`: robots in the world frame of a floor marker, live. One JSON line per
//! processed frame on stdout, in frame order:
//! `{"frame", "t", "image"?, "world_visible", "robots": [{"id", "x", "y", "z", "yaw",
//! "age_ms", "stale", "seen", "cov"?, "truth"?}], "latency_ms", "smoothed"?}`; with
//! `--serve`, the same lines go to every TCP client, which may send odometry to get the
//! odometry ↔ world conversion back (see `overcam::localize::server`).
//!
//! Exit codes: 0 at the end of the source or on Ctrl-C; 1 when some inputs could not be read
//! (the others were processed); 2 for bad arguments or a source that cannot start.

use super::common::is_broken_pipe;
use anyhow::{bail, Context};
use overcam::aruco::{CornerRefine, Detector, DetectorParameters, Dictionary};
use overcam::camera::{read_calibration, CameraModel};
use overcam::localize::server::{Server, ServerConfig};
use overcam::localize::tracker::{RecvError, Smoothing, Status};
use overcam::localize::{
    ImageFolder, Localizer, LocalizerConfig, RobotSpec, SyntheticArena, Tracker, TrackerConfig,
};
use overcam::pose::MarkerLengths;
use overcam::sim::arena::Arena;
use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// Pixel format asked of a webcam.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum PixelFormatArg {
    /// Motion JPEG.
    Mjpeg,
    /// YUYV 4:2:2.
    Yuyv,
}

/// Arguments of `overcam localize`.
#[derive(Debug, clap::Args)]
#[command(group(
    clap::ArgGroup::new("source")
        .required(true)
        .args(["camera", "images", "synthetic"])
))]
pub struct Args {
    /// Calibration file (OpenCV YAML, ROS YAML or JSON) [default with --synthetic: the
    /// arena's camera].
    #[arg(long, value_name = "FILE")]
    calib: Option<PathBuf>,
    /// Marker side in metres (the black square), for all ids, or ID=METRES per id (repeat)
    /// [default with --synthetic: the arena's markers].
    #[arg(
        long = "marker-length",
        value_name = "METRES|ID=METRES",
        allow_negative_numbers = true
    )]
    marker_length: Vec<String>,
    /// Id of the floor marker that defines the world frame [default: 0, or the arena's].
    #[arg(long, value_name = "ID")]
    world_marker: Option<u32>,
    /// A robot to track: its marker id and the marker's height above the floor in metres
    /// (default 0) (repeat) [default with --synthetic: the arena's robots].
    #[arg(long = "robot", value_name = "ID[:HEIGHT_M]")]
    robots: Vec<String>,
    /// Dictionary (OpenCV's name without DICT_, lower case, or a custom dictionary YAML).
    #[arg(long, default_value = "4x4_50")]
    dict: String,
    /// Webcam index (as `overcam cameras` lists them; feature `camera`).
    #[arg(long, value_name = "INDEX")]
    camera: Option<u32>,
    /// Webcam resolution, WIDTHxHEIGHT.
    #[arg(long, value_name = "WxH", requires = "camera")]
    resolution: Option<String>,
    /// Webcam pixel format.
    #[arg(long, value_enum, requires = "camera")]
    pixel_format: Option<PixelFormatArg>,
    /// A folder, a glob (quote it: 'frames/*.png') or one image: every frame is processed.
    #[arg(long, value_name = "PATH")]
    images: Option<PathBuf>,
    /// The synthetic arena: a robot driving a figure of eight, with the truth in every line.
    #[arg(long)]
    synthetic: bool,
    /// Serve the states and odometry conversions as JSON lines over TCP at ADDR
    /// (e.g. 127.0.0.1:7878; port 0 picks one, reported on stderr as `listening on ADDR`).
    #[arg(long, value_name = "ADDR")]
    serve: Option<String>,
    /// Allow --serve on an address that is not loopback.
    #[arg(long, requires = "serve")]
    allow_remote: bool,
    /// Frames per second: paces --images and --synthetic (default: as fast as possible),
    /// requested of --camera.
    #[arg(long, value_name = "F")]
    fps: Option<f64>,
    /// Stop after N frames.
    #[arg(long, value_name = "N")]
    frames: Option<u64>,
    /// A robot not seen for longer than this is reported stale, milliseconds.
    #[arg(long, value_name = "MS", default_value_t = overcam::localize::tracker::DEFAULT_STALE_MS)]
    stale_ms: u64,
    /// Smooth x, y and yaw with a constant-velocity filter (flagged `"smoothed": true`).
    #[arg(long)]
    smooth: bool,
}

static INTERRUPTED: AtomicBool = AtomicBool::new(false);

#[cfg(unix)]
fn install_interrupt_handler() {
    extern "C" fn on_signal(_sig: i32) {
        // Only an atomic store: async-signal-safe.
        INTERRUPTED.store(true, Ordering::SeqCst);
    }
    extern "C" {
        fn signal(signum: i32, handler: extern "C" fn(i32)) -> usize;
    }
    const SIGINT: i32 = 2;
    const SIGTERM: i32 = 15;
    // SAFETY: `signal` is the C library's; the handler only stores to an atomic, which is
    // async-signal-safe, and lives for the whole program.
    unsafe {
        signal(SIGINT, on_signal);
        signal(SIGTERM, on_signal);
    }
}

#[cfg(not(unix))]
fn install_interrupt_handler() {}

/// `ID[:HEIGHT_M]`.
fn parse_robot(spec: &str) -> anyhow::Result<RobotSpec> {
    let (id, height) = match spec.split_once(':') {
        Some((id, h)) => (id, Some(h)),
        None => (spec, None),
    };
    let id: u32 = id
        .trim()
        .parse()
        .with_context(|| format!("--robot {spec}: '{id}' is not a marker id"))?;
    let height_m = match height {
        Some(h) => {
            let v: f64 = h
                .trim()
                .parse()
                .with_context(|| format!("--robot {spec}: '{h}' is not a height in metres"))?;
            if !v.is_finite() {
                bail!("--robot {spec}: the height must be finite");
            }
            v
        }
        None => 0.0,
    };
    Ok(RobotSpec::new(id, height_m))
}

struct Setup {
    camera: CameraModel,
    world_marker: u32,
    robots: Vec<RobotSpec>,
    lengths: MarkerLengths,
}

fn setup(args: &Args, robots: Vec<RobotSpec>, arena: Option<&Arena>) -> anyhow::Result<Setup> {
    let camera = match (&args.calib, arena) {
        (Some(path), _) => read_calibration(path)?.model,
        (None, Some(a)) => *a.camera(),
        (None, None) => bail!("--calib FILE is required (except with --synthetic)"),
    };
    let robots: Vec<RobotSpec> = if !robots.is_empty() {
        robots
    } else if let Some(a) = arena {
        a.config()
            .robots
            .iter()
            .map(|r| RobotSpec::new(r.id, r.height_m))
            .collect()
    } else {
        bail!("give at least one --robot ID[:HEIGHT_M]");
    };
    let lengths = if !args.marker_length.is_empty() {
        MarkerLengths::parse(&args.marker_length)?
    } else if let Some(a) = arena {
        let mut l = MarkerLengths::default();
        for m in &a.config().floor_markers {
            l.per_id.insert(m.id, m.side_m);
        }
        for r in &a.config().robots {
            l.per_id.insert(r.id, r.side_m);
        }
        l
    } else {
        bail!("--marker-length METRES|ID=METRES is required (except with --synthetic)");
    };
    let world_marker = args
        .world_marker
        .or_else(|| arena.and_then(|a| a.config().floor_markers.first().map(|m| m.id)))
        .unwrap_or(overcam::localize::DEFAULT_WORLD_MARKER);
    Ok(Setup {
        camera,
        world_marker,
        robots,
        lengths,
    })
}

/// Runs `overcam localize`.
pub fn run(args: &Args) -> anyhow::Result<ExitCode> {
    if let Some(f) = args.fps {
        if !(f.is_finite() && f > 0.0) {
            bail!("--fps {f} must be a positive number of frames per second");
        }
    }
    if args.frames == Some(0) {
        bail!("--frames must be at least 1");
    }
    #[cfg(not(feature = "camera"))]
    if args.camera.is_some() {
        bail!("--camera needs overcam built with the `camera` feature (cargo build --features camera)");
    }
    // Everything that can be checked cheaply is checked before the arena is built.
    let robots: Vec<RobotSpec> = args
        .robots
        .iter()
        .map(|s| parse_robot(s))
        .collect::<anyhow::Result<_>>()?;
    if !args.marker_length.is_empty() {
        MarkerLengths::parse(&args.marker_length)?;
    }
    if let Some(addr) = &args.serve {
        let mut config = ServerConfig::new(addr.clone());
        config.allow_remote = args.allow_remote;
        config.resolve()?;
    }
    let arena = if args.synthetic {
        Some(Arena::default_1080p().context("cannot build the synthetic arena")?)
    } else {
        None
    };
    let s = setup(args, robots, arena.as_ref())?;
    let dictionary = Dictionary::load(&args.dict)?;
    let params = DetectorParameters {
        corner_refinement_method: CornerRefine::Subpix,
        ..DetectorParameters::default()
    };
    let detector = Detector::new(dictionary, params)?;
    let config = LocalizerConfig::new(s.world_marker, s.robots, s.lengths);
    let localizer = Localizer::new(s.camera, detector, config)?;
    let tracker_config = TrackerConfig {
        stale_after: Duration::from_millis(args.stale_ms),
        smoothing: args.smooth.then(Smoothing::default),
        ..TrackerConfig::default()
    };

    let mut tracker = Tracker::new(tracker_config);
    let output = tracker.subscribe_all();
    if let Some(arena) = arena {
        tracker.run(SyntheticArena::new(arena, args.frames, args.fps), localizer)?;
    } else if let Some(path) = &args.images {
        let folder = ImageFolder::open(path, args.fps)?;
        let mut files = folder.files().to_vec();
        if let Some(n) = args.frames {
            files.truncate(usize::try_from(n).unwrap_or(usize::MAX));
        }
        let folder =
            ImageFolder::from_files(files, args.fps).with_limits(super::common::image_limits());
        tracker.run(folder, localizer)?;
    } else {
        run_camera(args, &mut tracker, localizer)?;
    }

    let server = match &args.serve {
        Some(addr) => {
            let mut config = ServerConfig::new(addr.clone());
            config.allow_remote = args.allow_remote;
            let server = Server::start(tracker.handle(), config)?;
            eprintln!("overcam: listening on {}", server.local_addr());
            Some(server)
        }
        None => None,
    };
    install_interrupt_handler();

    let started = Instant::now();
    let mut latencies: Vec<f64> = Vec::new();
    let mut failed_inputs = 0u64;
    let mut fatal = None;
    let mut stdout = std::io::stdout().lock();
    let result: anyhow::Result<()> = (|| {
        loop {
            if INTERRUPTED.load(Ordering::SeqCst) {
                break;
            }
            let state = match output.recv_timeout(Duration::from_millis(100)) {
                Ok(s) => s,
                Err(RecvError::Timeout) => continue,
                Err(RecvError::Ended) => break,
            };
            match &state.status {
                Status::Ok | Status::FrameError { .. } => {
                    if let Status::FrameError { reason } = &state.status {
                        failed_inputs += 1;
                        eprintln!("overcam: frame {}: {reason}", state.frame);
                    }
                    latencies.push(state.latency_ms);
                    writeln!(stdout, "{}", state.to_json())?;
                    stdout.flush()?;
                    if args.frames.is_some_and(|n| latencies.len() as u64 >= n) {
                        break;
                    }
                }
                Status::Skipped { path, reason } => {
                    failed_inputs += 1;
                    eprintln!("overcam: {}: {reason}", path.display());
                }
                Status::Retrying {
                    reason,
                    attempt,
                    retry_in,
                } => eprintln!(
                    "overcam: {reason} (attempt {attempt}, retrying in {} ms)",
                    retry_in.as_millis()
                ),
                Status::Failed { reason } => {
                    fatal = Some(reason.clone());
                }
            }
        }
        Ok(())
    })();
    drop(server);
    tracker.stop();
    let elapsed = started.elapsed().as_secs_f64();
    match result {
        Err(e) if is_broken_pipe(&e) => return Ok(ExitCode::SUCCESS),
        Err(e) => return Err(e),
        Ok(()) => {}
    }
    summary(&tracker, &mut latencies, elapsed);
    if let Some(reason) = fatal.or_else(|| tracker.failure()) {
        bail!("{reason}");
    }
    Ok(if failed_inputs > 0 {
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    })
}

fn summary(tracker: &Tracker, latencies: &mut [f64], elapsed_s: f64) {
    let st = tracker.stats();
    latencies.sort_by(f64::total_cmp);
    let pct = |p: f64| {
        if latencies.is_empty() {
            0.0
        } else {
            latencies[((latencies.len() - 1) as f64 * p).round() as usize]
        }
    };
    let mean = if latencies.is_empty() {
        0.0
    } else {
        latencies.iter().sum::<f64>() / latencies.len() as f64
    };
    eprintln!(
        "overcam: {} captured, {} processed, {} dropped, {} skipped in {:.2} s ({:.1} frames/s processed); capture→publish latency mean {:.1} ms, p50 {:.1}, p95 {:.1}, max {:.1}",
        st.captured,
        st.processed,
        st.dropped,
        st.skipped,
        elapsed_s,
        st.processed as f64 / elapsed_s.max(1e-9),
        mean,
        pct(0.5),
        pct(0.95),
        pct(1.0),
    );
}

#[cfg(feature = "camera")]
fn run_camera(args: &Args, tracker: &mut Tracker, localizer: Localizer) -> anyhow::Result<()> {
    use overcam::localize::source::{PixelFormat, Webcam, WebcamConfig};
    let Some(index) = args.camera else {
        bail!("give one of --camera INDEX, --images PATH or --synthetic");
    };
    let resolution = match &args.resolution {
        Some(r) => {
            let parsed = r
                .split_once(['x', 'X'])
                .and_then(|(w, h)| Some((w.trim().parse().ok()?, h.trim().parse().ok()?)));
            match parsed {
                Some((w, h)) if w > 0 && h > 0 => Some((w, h)),
                _ => bail!("--resolution {r}: expected WIDTHxHEIGHT, e.g. 1920x1080"),
            }
        }
        None => None,
    };
    let config = WebcamConfig {
        index,
        resolution,
        fps: args.fps.map(|f| f.round().max(1.0) as u32),
        format: args.pixel_format.map(|p| match p {
            PixelFormatArg::Mjpeg => PixelFormat::Mjpeg,
            PixelFormatArg::Yuyv => PixelFormat::Yuyv,
        }),
    };
    // Open once here so that a camera that is not there at all fails fast (exit 2); a camera
    // that disappears later is retried by the tracker.
    tracker.run_with(
        move || {
            let mut cam = Webcam::new(config);
            cam.connect()?;
            Ok(cam)
        },
        localizer,
    )?;
    Ok(())
}

#[cfg(not(feature = "camera"))]
fn run_camera(_args: &Args, _tracker: &mut Tracker, _localizer: Localizer) -> anyhow::Result<()> {
    bail!("--camera needs overcam built with the `camera` feature (cargo build --features camera)")
}
