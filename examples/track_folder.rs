//! Tracks robots in the world frame of a floor marker through a folder of frames (a recording
//! of the overhead camera): the tracker's capture and processing threads run on the frames in
//! order and every frame's world poses are printed. A webcam (cargo feature `camera`,
//! `overcam::localize::Webcam`) is another frame source for the same tracker.
//!
//! ```text
//! cargo run --release --example track_folder -- FOLDER CALIB WORLD_ID ROBOT_ID:HEIGHT_M SIDE_M
//! cargo run --release --example track_folder -- frames/ calib/webcam.yaml 0 1:0.06 0.05
//! ```
//!
//! The dictionary is 4x4_50; every marker is `SIDE_M` metres across; the robot's marker is
//! `HEIGHT_M` above the floor.

use overcam::aruco::{CornerRefine, Detector, DetectorParameters, Dictionary};
use overcam::camera::read_calibration;
use overcam::localize::{
    ImageFolder, Localizer, LocalizerConfig, RobotSpec, State, Tracker, TrackerConfig,
};
use overcam::pose::MarkerLengths;
use std::path::Path;

type Result<T> = std::result::Result<T, Box<dyn std::error::Error>>;

/// The tracker's state after every frame of `folder`, in order.
fn track(
    folder: &Path,
    calib: &Path,
    world_id: u32,
    robot: RobotSpec,
    side_m: f64,
) -> Result<Vec<State>> {
    let camera = read_calibration(calib)?.model;
    let params = DetectorParameters {
        corner_refinement_method: CornerRefine::Subpix,
        ..DetectorParameters::default()
    };
    let detector = Detector::new(Dictionary::predefined("4x4_50")?.clone(), params)?;
    let config = LocalizerConfig::new(world_id, vec![robot], MarkerLengths::uniform(side_m)?);
    let localizer = Localizer::new(camera, detector, config)?;
    let mut tracker = Tracker::new(TrackerConfig::default());
    let states = tracker.subscribe_all();
    tracker.run(ImageFolder::open(folder, None)?, localizer)?;
    tracker.wait();
    if let Some(reason) = tracker.failure() {
        return Err(reason.into());
    }
    Ok(std::iter::from_fn(|| states.try_recv())
        .filter(State::is_frame)
        .collect())
}

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [folder, calib, world, robot, side] = args.as_slice() else {
        return Err("usage: track_folder FOLDER CALIB WORLD_ID ROBOT_ID:HEIGHT_M SIDE_M".into());
    };
    let (id, height) = robot.split_once(':').ok_or("the robot is ID:HEIGHT_M")?;
    let robot = RobotSpec::new(id.parse()?, height.parse()?);
    let states = track(
        Path::new(folder),
        Path::new(calib),
        world.parse()?,
        robot,
        side.parse()?,
    )?;
    for state in states {
        for r in state.robots.iter().filter(|r| r.seen) {
            let p = &r.pose;
            let yaw = p.yaw.to_degrees();
            println!(
                "frame {}: robot {} at x {:.4} y {:.4} m, yaw {yaw:.1}°",
                state.frame, r.id, p.x, p.y
            );
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use overcam::camera::{write_calibration, CalibFormat, Calibration};
    use overcam::localize::RobotSpec;
    use overcam_sim::arena::{Arena, ARENA_MARKER_SIDE_M, ARENA_ROBOT_ID, ARENA_WORLD_ID};

    /// Three frames of the synthetic arena written as PNG, with the arena camera's calibration
    /// file: the robot is found in every frame within 1 cm of the truth.
    #[test]
    fn tracks_the_robot_of_rendered_arena_frames() {
        let arena = Arena::default_1080p().unwrap();
        let dir = tempfile::tempdir().unwrap();
        let mut truth = Vec::new();
        for i in 0..3 {
            let frame = arena.frame(i).unwrap();
            frame
                .image
                .save(dir.path().join(format!("frame{i}.png")))
                .unwrap();
            truth.push(frame.robots[0].pose);
        }
        let calib = dir.path().join("arena.yaml");
        let calibration = Calibration {
            model: *arena.camera(),
            image_size: Some(arena.config().size),
            rms_px: None,
            camera_name: None,
        };
        write_calibration(&calib, &calibration, CalibFormat::OpenCvYaml).unwrap();
        let height = arena.config().robots[0].height_m;
        let robot = RobotSpec::new(ARENA_ROBOT_ID, height);
        let states = super::track(
            dir.path(),
            &calib,
            ARENA_WORLD_ID,
            robot,
            ARENA_MARKER_SIDE_M,
        )
        .unwrap();
        assert_eq!(states.len(), 3);
        for (state, truth) in states.iter().zip(&truth) {
            let r = state.robot(ARENA_ROBOT_ID).unwrap();
            assert!(r.seen, "frame {}", state.frame);
            let error = ((r.pose.x - truth.x).powi(2) + (r.pose.y - truth.y).powi(2)).sqrt();
            assert!(error < 0.01, "frame {}: {error} m", state.frame);
        }
    }
}
