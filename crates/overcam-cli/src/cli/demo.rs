//! `overcam demo`: the experiment on the built-in course. The robot drives to a cube, lifts
//! it, turns 2.5 times and drives back, once on wheel odometry alone and once corrected by the
//! overhead camera, over several seeds; prints the table of results and writes
//! `results.json`, `arena.png` and `errors.png`.

use super::common::{write_image, write_output};
use anyhow::{bail, Context};
use image::DynamicImage;
use indicatif::{ProgressBar, ProgressStyle};
use overcam_sim::experiment::{
    run_experiment, Condition, ConditionSummary, ExperimentConfig, ExperimentResults,
    DEFAULT_CONTROL_HZ,
};
use overcam_sim::plot::{arena_image, error_image, typical_seed};
use std::fmt::Write as _;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::{Duration, Instant};

/// Seeds of the demo by default (runs per condition).
const DEFAULT_SEEDS: usize = 5;
/// Most seeds accepted: each one is two full runs, the camera run rendering every frame.
const MAX_SEEDS: u64 = 10_000;
/// Slowest `--camera-fps`, hertz: one frame every 10 s, the course takes about a minute.
const MIN_CAMERA_FPS: f64 = 0.1;

/// Arguments of `overcam demo`.
#[derive(Debug, clap::Args)]
#[command(after_help = "Examples:\n  \
    overcam demo\n  \
    overcam demo --out results --seeds 20\n  \
    overcam demo --seeds 1 --camera-fps 2 --threads 2")]
pub struct Args {
    /// Folder for results.json, arena.png and errors.png (created when missing).
    #[arg(long, default_value = "overcam-demo", value_name = "DIR")]
    out: PathBuf,
    /// Seeds 1 to N, N from 1 to 10000: each seed is one run per condition.
    #[arg(
        long,
        default_value_t = DEFAULT_SEEDS,
        value_name = "N",
        value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(1..=MAX_SEEDS)
    )]
    seeds: usize,
    /// Camera frame rate, hertz, 0.1 to 50 (the control rate) (default: the demo's, see
    /// results.json's camera_fps).
    #[arg(
        long,
        value_name = "HZ",
        allow_negative_numbers = true,
        value_parser = super::common::number_in(MIN_CAMERA_FPS, DEFAULT_CONTROL_HZ, "hertz, at most the control rate")
    )]
    camera_fps: Option<f64>,
    /// Worker threads for rendering and detection, 1 to 256 (default: all cores).
    #[arg(long, value_name = "N", value_parser = super::common::threads_parser())]
    threads: Option<usize>,
}

/// Runs `overcam demo`.
pub fn run(args: &Args) -> anyhow::Result<ExitCode> {
    super::common::thread_pool(args.threads)?;
    let mut config = ExperimentConfig::default_demo(args.seeds)?;
    if let Some(fps) = args.camera_fps {
        config.camera_fps = fps;
    }
    // Fail on an unusable folder now, not after the runs.
    prepare_out_dir(&args.out)?;

    let runs = config.seeds.len() * Condition::ALL.len();
    let spinner = ProgressBar::new_spinner();
    if let Ok(style) = ProgressStyle::with_template("{spinner} {msg} ({elapsed})") {
        spinner.set_style(style);
    }
    spinner.set_message(format!(
        "running {runs} runs ({} seeds x odometry, camera)",
        config.seeds.len()
    ));
    spinner.enable_steady_tick(Duration::from_millis(200));
    let started = Instant::now();
    let results = run_experiment(&config);
    spinner.finish_and_clear();
    let results = results.context("the experiment failed")?;
    eprintln!(
        "overcam: {runs} runs in {:.1} s",
        started.elapsed().as_secs_f64()
    );

    let mut stdout = std::io::stdout().lock();
    stdout.write_all(table(&results).as_bytes())?;
    stdout.flush()?;
    let written = write_outputs(&results, &args.out)?;
    for line in written {
        eprintln!("overcam: wrote {line}");
    }
    Ok(ExitCode::SUCCESS)
}

/// Creates the output folder and checks that a file can be written there.
fn prepare_out_dir(dir: &Path) -> anyhow::Result<()> {
    if dir.exists() && !dir.is_dir() {
        bail!(
            "cannot use {} as the output folder: it is a file",
            dir.display()
        );
    }
    std::fs::create_dir_all(dir)
        .with_context(|| format!("cannot create the output folder {}", dir.display()))?;
    let probe = dir.join(".overcam-demo-write-test");
    std::fs::write(&probe, b"")
        .with_context(|| format!("cannot write into the output folder {}", dir.display()))?;
    // The probe is empty and ours; failing to remove it is harmless.
    let _ = std::fs::remove_file(&probe);
    Ok(())
}

/// Writes `results.json`, `arena.png` (the typical seed) and `errors.png` into `dir`, each
/// through a temporary file ([`write_output`]); returns one line per file for the user.
fn write_outputs(results: &ExperimentResults, dir: &Path) -> anyhow::Result<Vec<String>> {
    let mut written = Vec::new();
    let json_path = dir.join("results.json");
    let json =
        serde_json::to_string_pretty(&results.to_json()).context("cannot serialize the results")?;
    write_output(&json_path, (json + "\n").as_bytes())?;
    written.push(format!(
        "{} (statistics per condition and every run)",
        json_path.display()
    ));
    if let Some(seed) = typical_seed(results) {
        let arena = dir.join("arena.png");
        write_image(
            &DynamicImage::ImageRgb8(arena_image(results, seed)?),
            &arena,
        )?;
        written.push(format!(
            "{} (paths of seed {seed}, the median odometry run)",
            arena.display()
        ));
    }
    let errors = dir.join("errors.png");
    write_image(&DynamicImage::ImageRgb8(error_image(results)?), &errors)?;
    written.push(format!(
        "{} (position and heading error against time)",
        errors.display()
    ));
    Ok(written)
}

/// One row of the table: a statistic and its value under each condition.
struct Row {
    name: String,
    odometry: String,
    camera: String,
    ratio: String,
}

fn mm(v: f64) -> String {
    format!("{v:.1}")
}

fn deg(v: f64) -> String {
    format!("{v:.2}")
}

/// Odometry over camera, or "-" when the camera's value is zero (or either is not finite).
fn ratio(odometry: f64, camera: f64) -> String {
    let r = odometry / camera;
    if camera > 0.0 && r.is_finite() {
        format!("{r:.1}x")
    } else {
        "-".into()
    }
}

fn rows(results: &ExperimentResults) -> Vec<Row> {
    let o = results.summary(Condition::Odometry);
    let c = results.summary(Condition::Camera);
    let turns = results.config.controller.spin_turns;
    let row = |name: String, f: &dyn Fn(&ConditionSummary) -> String| Row {
        name,
        odometry: f(&o),
        camera: f(&c),
        ratio: String::new(),
    };
    let with_ratio =
        |name: &str, f: &dyn Fn(&ConditionSummary) -> f64, fmt: fn(f64) -> String| Row {
            name: name.into(),
            odometry: fmt(f(&o)),
            camera: fmt(f(&c)),
            ratio: ratio(f(&o), f(&c)),
        };
    vec![
        with_ratio(
            "final position error, median (mm)",
            &|s| s.final_position_error_mm.median,
            mm,
        ),
        with_ratio(
            "final position error, max (mm)",
            &|s| s.final_position_error_mm.max,
            mm,
        ),
        with_ratio(
            "final heading error, median (°)",
            &|s| s.final_heading_error_deg.median,
            deg,
        ),
        with_ratio(
            "final heading error, max (°)",
            &|s| s.final_heading_error_deg.max,
            deg,
        ),
        with_ratio(
            &format!("heading error after the {turns} turns, median (°)"),
            &|s| s.heading_error_after_turns_deg.median,
            deg,
        ),
        with_ratio(
            &format!("heading error after the {turns} turns, max (°)"),
            &|s| s.heading_error_after_turns_deg.max,
            deg,
        ),
        row("min clearance, worst run (mm)".into(), &|s| {
            if s.worst_clearance_mm.is_finite() {
                mm(s.worst_clearance_mm)
            } else {
                "-".into()
            }
        }),
        row("runs with collisions / runs".into(), &|s| {
            format!("{} / {}", s.runs_with_collisions, s.runs)
        }),
        row("collisions (contacts, all runs)".into(), &|s| {
            s.collisions.to_string()
        }),
        Row {
            // Odometry alone renders no frames.
            name: "camera frames the localizer saw the robot in".into(),
            odometry: "-".into(),
            camera: format!("{:.1} %", 100.0 * c.seen_share),
            ratio: String::new(),
        },
        row("runs completed / runs".into(), &|s| {
            format!("{} / {}", s.completed, s.runs)
        }),
    ]
}

/// The results as a Markdown table (readable as is, pasteable into the README), with a title
/// line naming the seeds and the camera rate.
fn table(results: &ExperimentResults) -> String {
    let rows = rows(results);
    let header = Row {
        name: "statistic".into(),
        odometry: Condition::Odometry.name().into(),
        camera: Condition::Camera.name().into(),
        ratio: "odometry / camera".into(),
    };
    let width = |f: &dyn Fn(&Row) -> &str| {
        rows.iter()
            .chain(std::iter::once(&header))
            .map(|r| f(r).chars().count())
            .max()
            .unwrap_or(0)
    };
    let w = [
        width(&|r| &r.name),
        width(&|r| &r.odometry),
        width(&|r| &r.camera),
        width(&|r| &r.ratio),
    ];
    let pad = |s: &str, n: usize, right: bool| {
        let fill = " ".repeat(n.saturating_sub(s.chars().count()));
        if right {
            format!("{fill}{s}")
        } else {
            format!("{s}{fill}")
        }
    };
    let line = |r: &Row| {
        format!(
            "| {} | {} | {} | {} |\n",
            pad(&r.name, w[0], false),
            pad(&r.odometry, w[1], true),
            pad(&r.camera, w[2], true),
            pad(&r.ratio, w[3], true)
        )
    };
    let cfg = &results.config;
    let mut out = format!(
        "overcam demo: {} seed{} per condition, camera at {} Hz, control at {} Hz\n\n",
        cfg.seeds.len(),
        if cfg.seeds.len() == 1 { "" } else { "s" },
        cfg.camera_fps,
        cfg.control_hz
    );
    out.push_str(&line(&header));
    let _ = writeln!(
        out,
        "|{}|{}:|{}:|{}:|",
        "-".repeat(w[0] + 2),
        "-".repeat(w[1] + 1),
        "-".repeat(w[2] + 1),
        "-".repeat(w[3] + 1)
    );
    for r in &rows {
        out.push_str(&line(r));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use overcam::localize::Pose2;
    use overcam_sim::course::CubeState;
    use overcam_sim::experiment::{RunResult, TraceSample};

    fn run(seed: u64, condition: Condition, error_m: f64, collisions: u32) -> RunResult {
        let trace = (0..50)
            .map(|i| {
                let t = i as f64 * 0.5;
                let truth = Pose2::new(0.1 + 0.01 * t, 0.25, 0.0);
                let believed = Pose2::new(truth.x, truth.y + error_m * t / 25.0, 0.01);
                TraceSample {
                    t_s: t,
                    truth,
                    believed,
                    odometry: believed,
                    seen: condition == Condition::Camera,
                    clearance_m: 0.05,
                    cube: CubeState::OnFloor,
                }
            })
            .collect();
        let camera = condition == Condition::Camera;
        RunResult {
            seed,
            condition,
            completed: true,
            final_position_error_m: error_m,
            final_heading_error_rad: error_m,
            heading_error_after_turns_rad: 0.5 * error_m,
            min_clearance_m: 0.02 - error_m,
            collisions,
            frames: if camera { 100 } else { 0 },
            frames_seen: if camera { 95 } else { 0 },
            duration_s: 25.0,
            trace,
        }
    }

    fn results() -> ExperimentResults {
        let mut config = ExperimentConfig::default_demo(3).unwrap();
        config.camera_fps = 5.0;
        let runs = vec![
            run(1, Condition::Odometry, 0.100, 1),
            run(1, Condition::Camera, 0.004, 0),
            run(2, Condition::Odometry, 0.050, 0),
            run(2, Condition::Camera, 0.002, 0),
            run(3, Condition::Odometry, 0.070, 2),
            run(3, Condition::Camera, 0.003, 0),
        ];
        ExperimentResults { config, runs }
    }

    fn cells(table: &str, statistic: &str) -> Vec<String> {
        let line = table
            .lines()
            .find(|l| l.starts_with(&format!("| {statistic}")))
            .unwrap_or_else(|| panic!("no row {statistic} in\n{table}"));
        line.trim_matches('|')
            .split('|')
            .map(|c| c.trim().to_string())
            .collect()
    }

    #[test]
    fn table_rows_hold_each_conditions_statistics_and_the_ratio() {
        let t = table(&results());
        assert_eq!(
            cells(&t, "final position error, median"),
            ["final position error, median (mm)", "70.0", "3.0", "23.3x"]
        );
        assert_eq!(
            cells(&t, "final position error, max"),
            ["final position error, max (mm)", "100.0", "4.0", "25.0x"]
        );
        assert_eq!(cells(&t, "runs with collisions")[1..3], ["2 / 3", "0 / 3"]);
        assert_eq!(cells(&t, "collisions (contacts")[1..3], ["3", "0"]);
        // 0.02 m - 0.1 m: the worst odometry run is 80 mm into a wall.
        assert_eq!(cells(&t, "min clearance")[1..3], ["-80.0", "16.0"]);
        assert_eq!(cells(&t, "camera frames")[2], "95.0 %");
        assert!(t.contains("after the 2.5 turns"), "{t}");
    }

    #[test]
    fn table_lines_are_aligned() {
        let t = table(&results());
        let widths: Vec<usize> = t
            .lines()
            .filter(|l| l.starts_with('|'))
            .map(|l| l.chars().count())
            .collect();
        assert!(widths.len() > 10, "{t}");
        assert!(widths.iter().all(|&w| w == widths[0]), "{t}");
    }

    #[test]
    fn ratio_of_a_zero_camera_error_is_a_dash() {
        assert_eq!(ratio(10.0, 0.0), "-");
        assert_eq!(ratio(f64::NAN, 1.0), "-");
        assert_eq!(ratio(10.0, 4.0), "2.5x");
    }

    #[test]
    fn outputs_are_written_and_results_json_has_the_contract() {
        let dir = tempfile::tempdir().unwrap();
        let written = write_outputs(&results(), dir.path()).unwrap();
        assert_eq!(written.len(), 3, "{written:?}");
        let text = std::fs::read_to_string(dir.path().join("results.json")).unwrap();
        let v: serde_json::Value = serde_json::from_str(&text).unwrap();
        let odo = &v["conditions"]["odometry"];
        assert_eq!(odo["final_position_error_mm"]["median"], 70.0);
        assert_eq!(odo["final_position_error_mm"]["max"], 100.0);
        assert_eq!(odo["collisions"], 3);
        let cam = &v["conditions"]["camera"];
        assert!(cam["final_heading_error_deg"]["max"].is_f64(), "{cam}");
        assert_eq!(cam["collisions"], 0);
        for png in ["arena.png", "errors.png"] {
            let img = image::open(dir.path().join(png)).unwrap();
            assert!(img.width() > 100 && img.height() > 100, "{png}");
        }
    }

    #[test]
    fn an_out_dir_that_is_a_file_is_refused_by_name() {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("taken");
        std::fs::write(&file, b"x").unwrap();
        let err = prepare_out_dir(&file).unwrap_err().to_string();
        assert!(err.contains("taken") && err.contains("is a file"), "{err}");
        let nested = dir.path().join("a").join("b");
        prepare_out_dir(&nested).unwrap();
        assert!(nested.is_dir());
        assert_eq!(std::fs::read_dir(&nested).unwrap().count(), 0);
    }
}
