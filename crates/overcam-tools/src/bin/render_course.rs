//! Renders the experiment's default course (`overcam_sim::course`) with the robot at a few
//! poses along its path, times the renderer, and writes the frames as grey PNGs.
//!
//! ```text
//! cargo run --release -p overcam-tools --bin render_course -- --out target/renders/course
//! ```
//!
//! Prints the time to build the renderer (ray map and the two static caches) and the wall
//! time of each frame (rendered one after the other, each using every core).

use anyhow::{bail, Context, Result};
use overcam::localize::Pose2;
use overcam_sim::course::{Course, CourseRenderer, CubeState};
use std::f64::consts::PI;
use std::path::PathBuf;
use std::time::Instant;

fn main() -> Result<()> {
    let mut out = PathBuf::from("target/renders/course");
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--out" => out = PathBuf::from(args.next().context("--out needs a folder")?),
            other => bail!("unknown argument {other:?} (use --out FOLDER)"),
        }
    }
    std::fs::create_dir_all(&out).with_context(|| format!("cannot create {}", out.display()))?;
    let course = Course::default_course()?;
    let t = Instant::now();
    let renderer = CourseRenderer::new(&course)?;
    println!("renderer built in {:.2} s", t.elapsed().as_secs_f64());
    let poses = [
        (course.start, CubeState::OnFloor),
        (Pose2::new(0.45, 0.25, 0.0), CubeState::OnFloor),
        (Pose2::new(0.80, 0.25, 0.0), CubeState::OnFloor),
        (Pose2::new(0.935, 0.25, 0.0), CubeState::Carried),
        (Pose2::new(0.935, 0.25, 2.0), CubeState::Carried),
        (Pose2::new(0.50, 0.25, PI), CubeState::Carried),
    ];
    let mut times = Vec::new();
    for (i, (pose, cube)) in poses.iter().enumerate() {
        let t = Instant::now();
        let frame = renderer.frame(i as u64, *pose, *cube)?;
        let dt = t.elapsed().as_secs_f64();
        times.push(dt);
        let path = out.join(format!("course_{i}.png"));
        frame.image.save(&path)?;
        println!(
            "frame {i}: robot at ({:.3}, {:.3}, {:.2} rad), cube {cube:?}: {:.3} s, world {}, robot {} -> {}",
            pose.x,
            pose.y,
            pose.yaw,
            dt,
            frame.world_visible,
            frame.robot_visible,
            path.display()
        );
    }
    times.sort_by(f64::total_cmp);
    println!("median frame time {:.3} s", times[times.len() / 2]);
    Ok(())
}
