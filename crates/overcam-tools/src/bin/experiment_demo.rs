//! Runs the experiment with the demo defaults and prints the summary and the wall time:
//! `cargo run --release -p overcam-tools --bin experiment_demo [SEEDS] [CAMERA_FPS] [PARALLEL_RUNS]`.

use overcam_sim::experiment::{run_experiment, Condition, ExperimentConfig};
use std::time::Instant;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let seeds: usize = args.next().map_or(Ok(3), |s| s.parse())?;
    let mut config = ExperimentConfig::default_demo(seeds)?;
    if let Some(fps) = args.next() {
        config.camera_fps = fps.parse()?;
    }
    if let Some(p) = args.next() {
        config.parallel_runs = p.parse()?;
    }
    let started = Instant::now();
    let results = run_experiment(&config)?;
    let wall = started.elapsed();
    for r in &results.runs {
        println!("{r}");
    }
    for c in Condition::ALL {
        println!("{}: {:?}", c.name(), results.summary(c));
    }
    println!(
        "{} seeds, camera {} fps, {} at once: {:.1} s wall",
        seeds,
        config.camera_fps,
        config.parallel_runs,
        wall.as_secs_f64()
    );
    Ok(())
}
