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
use overcam::aruco::{BoardSpec, CornerRefine, Detector, DetectorParameters, Dictionary};
use overcam::camera::{read_calibration, CameraModel};
use overcam::image_io::ImageLimits;
use overcam::localize::server::{Server, ServerConfig};
use overcam::localize::tracker::{RecvError, Smoothing, Status};
use overcam::localize::{
    ImageFolder, Localizer, LocalizerConfig, RobotSpec, Tracker, TrackerConfig, WorldMap,
};
use overcam::pose::MarkerLengths;
use overcam_sim::arena::{Arena, SyntheticArena};
use std::io::Write;
use std::path::{Path, PathBuf};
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
    /// Marker side in metres (the black square, 0.0001 to 100), for all ids, or ID=METRES per
    /// id (repeat) [default with --synthetic: the arena's markers].
    #[arg(
        long = "marker-length",
        value_name = "METRES|ID=METRES",
        allow_negative_numbers = true,
        value_parser = super::common::marker_length_spec
    )]
    marker_length: Vec<String>,
    /// Id of the floor marker that defines the world frame, an id of --dict [default: 0, or
    /// the arena's].
    #[arg(long, value_name = "ID")]
    world_marker: Option<u32>,
    /// Floor map JSON: several floor markers at known world poses that define the world frame
    /// together, so that covering one does not lose it (`{"markers": [{"id": 0, "x": 0, "y": 0,
    /// "yaw": 0, "size": 0.05}, ...]}`, metres and radians; `size` defaults to
    /// --marker-length) [default: the --world-marker alone at the origin].
    #[arg(long, value_name = "FILE", conflicts_with = "world_marker")]
    map: Option<PathBuf>,
    /// A board on the floor defines the world frame with all its markers, staying valid while
    /// robots cover some: the board file `overcam board ... --describe FILE` wrote (ChArUco or
    /// grid, JSON or YAML). World origin at the board's bottom-left corner as printed, x along
    /// its columns, y towards its top row, z up; its dictionary is the default --dict.
    #[arg(long, value_name = "FILE", conflicts_with_all = ["world_marker", "map", "synthetic"])]
    world_board: Option<PathBuf>,
    /// A robot to track: its marker id (an id of --dict) and the marker's height above the
    /// floor in metres, -10 to 10 (default 0) (repeat) [default with --synthetic: the arena's
    /// robots].
    #[arg(
        long = "robot",
        value_name = "ID[:HEIGHT_M]",
        allow_negative_numbers = true,
        value_parser = parse_robot
    )]
    robots: Vec<RobotSpec>,
    /// Dictionary (OpenCV's name without DICT_, lower case, or a custom dictionary YAML)
    /// [default: 4x4_50, or the dictionary of --world-board].
    #[arg(long)]
    dict: Option<std::ffi::OsString>,
    /// Webcam index, 0 to 255 (as `overcam cameras` lists them; feature `camera`).
    #[arg(long, value_name = "INDEX", value_parser = clap::value_parser!(u32).range(0..=255))]
    camera: Option<u32>,
    /// Webcam resolution, WIDTHxHEIGHT, each 1 to 16384 pixels.
    #[arg(long, value_name = "WxH", requires = "camera", value_parser = parse_resolution)]
    resolution: Option<(u32, u32)>,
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
    /// Frames per second, 0.001 to 1000: paces --images and --synthetic (default: as fast as
    /// possible), requested of --camera.
    #[arg(
        long,
        value_name = "F",
        allow_negative_numbers = true,
        value_parser = super::common::number_in(MIN_FPS, MAX_FPS, "frames per second")
    )]
    fps: Option<f64>,
    /// Stop after N frames (at least 1).
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u64).range(1..))]
    frames: Option<u64>,
    /// A robot not seen for longer than this is reported stale, milliseconds (1 to 86400000,
    /// a day).
    #[arg(
        long,
        value_name = "MS",
        default_value_t = overcam::localize::tracker::DEFAULT_STALE_MS,
        value_parser = clap::value_parser!(u64).range(1..=MAX_STALE_MS)
    )]
    stale_ms: u64,
    /// Smooth x, y and yaw with a constant-velocity filter (flagged `"smoothed": true`).
    #[arg(long)]
    smooth: bool,
    /// A floor marker whose corners move more than this from their running average is a
    /// jump (a moved camera; the line says `"world_jump"`), pixels RMS, 0.01 to 1e6.
    #[arg(
        long,
        value_name = "PX",
        default_value_t = overcam::localize::DEFAULT_JUMP_PX,
        value_parser = super::common::number_in(0.01, 1e6, "pixels")
    )]
    jump_px: f64,
    /// Jumping frames in a row that re-anchor the world frame (`"world_jump": "reanchored"`;
    /// before that the frame keeps the old world, `"held"`) [default: 3, and 1 with --images,
    /// whose stills may each be taken from another place], 1 to 10000.
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u32).range(1..=10_000))]
    jump_frames: Option<u32>,
}

/// Slowest `--fps`: one frame every 1000 s (a time-lapse); slower paces overflow nothing but
/// look like a hang.
const MIN_FPS: f64 = 0.001;
/// Fastest `--fps`: beyond any camera; a faster pace is "as fast as possible" anyway.
const MAX_FPS: f64 = 1000.0;
/// Longest `--stale-ms`: a day.
const MAX_STALE_MS: u64 = 86_400_000;
/// Largest |height| of `--robot ID:HEIGHT_M`, metres: a marker far above the floor is above
/// any overhead camera.
const MAX_ROBOT_HEIGHT_M: f64 = 10.0;
/// Largest side of `--resolution`, pixels (the decoder's limit).
const MAX_RESOLUTION_PX: u32 = overcam::image_io::MAX_IMAGE_SIDE_PX;

static INTERRUPTED: AtomicBool = AtomicBool::new(false);

#[cfg(unix)]
fn install_interrupt_handler() {
    extern "C" fn on_signal(_sig: libc::c_int) {
        // Only an atomic store: async-signal-safe.
        INTERRUPTED.store(true, Ordering::SeqCst);
    }
    let handler = on_signal as extern "C" fn(libc::c_int) as libc::sighandler_t;
    // SAFETY: the handler only stores to an atomic, which is async-signal-safe, and lives for
    // the whole program.
    unsafe {
        libc::signal(libc::SIGINT, handler);
        libc::signal(libc::SIGTERM, handler);
    }
}

#[cfg(not(unix))]
fn install_interrupt_handler() {}

/// `--robot ID[:HEIGHT_M]`, checked when the arguments are parsed.
fn parse_robot(spec: &str) -> Result<RobotSpec, String> {
    let (id, height) = match spec.split_once(':') {
        Some((id, h)) => (id, Some(h)),
        None => (spec, None),
    };
    let id: u32 = id
        .trim()
        .parse()
        .map_err(|_| format!("'{id}' is not a marker id"))?;
    let height_m = match height {
        Some(h) => {
            let v: f64 = h
                .trim()
                .parse()
                .map_err(|_| format!("'{h}' is not a height in metres"))?;
            if !(-MAX_ROBOT_HEIGHT_M..=MAX_ROBOT_HEIGHT_M).contains(&v) {
                return Err(format!(
                    "height {v} is outside [-{MAX_ROBOT_HEIGHT_M}, {MAX_ROBOT_HEIGHT_M}] (metres)"
                ));
            }
            v
        }
        None => 0.0,
    };
    Ok(RobotSpec::new(id, height_m))
}

/// `--resolution WIDTHxHEIGHT`, each side 1 to [`MAX_RESOLUTION_PX`].
fn parse_resolution(text: &str) -> Result<(u32, u32), String> {
    let parsed: Option<(u32, u32)> = text
        .split_once(['x', 'X'])
        .and_then(|(w, h)| Some((w.trim().parse().ok()?, h.trim().parse().ok()?)));
    match parsed {
        Some((w, h))
            if (1..=MAX_RESOLUTION_PX).contains(&w) && (1..=MAX_RESOLUTION_PX).contains(&h) =>
        {
            Ok((w, h))
        }
        Some(_) => Err(format!("each side must be 1 to {MAX_RESOLUTION_PX} pixels")),
        None => Err("expected WIDTHxHEIGHT, e.g. 1920x1080".into()),
    }
}

/// Fails unless `id` is one of the dictionary's markers.
fn check_id(dictionary: &Dictionary, option: &str, id: u32) -> anyhow::Result<()> {
    if (id as usize) >= dictionary.len() {
        bail!(
            "{option} {id} is not a marker of {} (ids 0 to {})",
            dictionary.label(),
            dictionary.len() - 1
        );
    }
    Ok(())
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
pub fn run(args: &Args, limits: &ImageLimits) -> anyhow::Result<ExitCode> {
    #[cfg(not(feature = "camera"))]
    if args.camera.is_some() {
        bail!("--camera needs overcam built with the `camera` feature (cargo build --features camera)");
    }
    // Everything that can be checked cheaply is checked before the arena is built.
    let robots: Vec<RobotSpec> = args.robots.clone();
    let board = match &args.world_board {
        Some(path) => Some(BoardSpec::load(path)?.build_named(path)?),
        None => None,
    };
    let dictionary =
        match (&args.dict, &board) {
            (Some(d), Some(b)) => {
                let given = super::common::load_dictionary(d)?;
                if &given != b.dictionary() {
                    bail!(
                    "--dict {} is not the dictionary of the board {} ({}): leave --dict out or \
                     give the board's",
                    d.to_string_lossy(),
                    args.world_board.as_deref().unwrap_or(Path::new("")).display(),
                    b.dictionary().label()
                );
                }
                given
            }
            (Some(d), None) => super::common::load_dictionary(d)?,
            (None, Some(b)) => b.dictionary().clone(),
            (None, None) => super::common::load_dictionary(std::ffi::OsStr::new("4x4_50"))?,
        };
    if let Some(id) = args.world_marker {
        check_id(&dictionary, "--world-marker", id)?;
    }
    for r in &robots {
        check_id(&dictionary, "--robot", r.id)?;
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
    let map = match &board {
        Some(b) => Some(WorldMap::from_board(b)),
        None => args.map.as_deref().map(WorldMap::load).transpose()?,
    };
    let s = setup(args, robots, arena.as_ref())?;
    let params = DetectorParameters {
        corner_refinement_method: CornerRefine::Subpix,
        ..DetectorParameters::default()
    };
    let detector = Detector::new(dictionary, params)?;
    let mut config = LocalizerConfig::new(s.world_marker, s.robots, s.lengths);
    config.map = map;
    config.jump_px = args.jump_px;
    config.jump_frames = args.jump_frames.unwrap_or(if args.images.is_some() {
        1
    } else {
        overcam::localize::DEFAULT_JUMP_FRAMES
    });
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
        // Entries that are not frames (subfolders, pipes) are left out: say which.
        for (entry, reason) in folder.ignored() {
            eprintln!("overcam: {}: {reason}", entry.display());
        }
        let mut files = folder.files().to_vec();
        if let Some(n) = args.frames {
            files.truncate(usize::try_from(n).unwrap_or(usize::MAX));
        }
        let folder = ImageFolder::from_files(files, args.fps).with_limits(*limits);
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
    let config = WebcamConfig {
        index,
        resolution: args.resolution,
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
