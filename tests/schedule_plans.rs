//! Every execution plan of the detector (`overcam::schedule::Plan`) gives the serial plan's
//! output bit for bit: the candidate groups (corners, contours, alternates, tree) and the
//! detection (ids, corners, rejected quads, with each corner refinement), on real photos of
//! every size in the shared sets (140x174 crop, 640x480, 799x533, 1280x960, 1080p, and a 4K
//! upscale of a 1080p photo) and on synthetic images, each plan run inside rayon pools of 2
//! and 4 threads (the paired plan's helper is a thread of its own) and the default plan of
//! each pool and of the calling thread.
//!
//! The photos come from `OVERCAM_DATA` (default `../shared/data`); without them the photo
//! test is skipped, and under `CI=true` it fails.
use crate::common;

use image::GrayImage;
use overcam::aruco::{
    marker_image, CandidateGroup, CornerRefine, Detection, Detector, DetectorParameters, Dictionary,
};
use overcam::parity::{find_candidates_with, threshold_windows, CandidateScratch};
use overcam::schedule::{Execution, Plan};

/// Every plan, with several worker and band counts (more bands than a small image has rows,
/// workers beyond the windows and the threads).
const PLANS: [Plan; 10] = [
    Plan::Serial,
    Plan::Paired,
    Plan::PerWindow { workers: 1 },
    Plan::PerWindow { workers: 2 },
    Plan::PerWindow { workers: 4 },
    Plan::Banded { bands: 1 },
    Plan::Banded { bands: 2 },
    Plan::Banded { bands: 3 },
    Plan::Banded { bands: 16 },
    Plan::Banded { bands: 4096 },
];

/// The bits of every corner, so that equal means identical (not merely `==` on floats).
fn group_bits(groups: &[CandidateGroup]) -> Vec<u32> {
    groups
        .iter()
        .flat_map(|g| std::iter::once(&g.candidate).chain(&g.alternates))
        .flat_map(|c| {
            c.corners
                .iter()
                .flat_map(|p| [p.x.to_bits(), p.y.to_bits()])
        })
        .collect()
}

fn detection_bits(d: &Detection) -> Vec<u64> {
    let marker = d.markers.iter().flat_map(|m| m.corners.iter());
    marker
        .chain(d.rejected.iter().flatten())
        .flat_map(|p| [p.x.to_bits(), p.y.to_bits()])
        .collect()
}

/// The serial plan's candidates and detections (one per refinement), then every plan's in
/// pools of 2 and 4 threads, and each pool's own choice, compared with them.
fn check_image(name: &str, gray: &GrayImage, dictionary: &Dictionary, params: &DetectorParameters) {
    let size = dictionary.marker_size();
    let windows = threshold_windows(params).expect("valid windows").len();
    let serial = Execution::serial();
    let candidates = |execution: &Execution| {
        find_candidates_with(gray, size, params, &mut CandidateScratch::new(), execution)
    };
    let refinements = [
        CornerRefine::None,
        CornerRefine::Subpix,
        CornerRefine::Contour,
    ];
    let mut detectors: Vec<Detector> = refinements
        .iter()
        .map(|&corner_refinement_method| {
            let p = DetectorParameters {
                corner_refinement_method,
                ..params.clone()
            };
            Detector::new(dictionary.clone(), p).expect("valid parameters")
        })
        .collect();
    let want_groups = candidates(&serial);
    let want: Vec<Detection> = detectors
        .iter_mut()
        .map(|d| d.detect_with(gray, &serial).expect("detects"))
        .collect();
    let want_bits = (
        group_bits(&want_groups),
        want.iter().map(detection_bits).collect::<Vec<_>>(),
    );
    // The detectors' first `n`: the refinements differ only in how the markers are refined
    // (in parallel or not, the same for every plan on 2+ threads), so most plans check the
    // first one only.
    let check = |what: String, execution: &Execution, detectors: &mut [Detector], n: usize| {
        let groups = candidates(execution);
        assert!(groups == want_groups, "{name}: candidates differ, {what}");
        let got: Vec<Detection> = detectors[..n]
            .iter_mut()
            .map(|d| d.detect_with(gray, execution).expect("detects"))
            .collect();
        assert!(got[..] == want[..n], "{name}: detections differ, {what}");
        let bits = (
            group_bits(&groups),
            got.iter().map(detection_bits).collect::<Vec<_>>(),
        );
        assert!(
            bits.0 == want_bits.0 && bits.1[..] == want_bits.1[..n],
            "{name}: corner bits differ, {what}"
        );
    };
    let all = detectors.len();
    // The plan the calling thread's pool chooses itself.
    let check_own = |place: String, detectors: &mut [Detector]| {
        let own = Execution::current();
        let plan = own.plan_for(gray.width(), gray.height(), windows);
        check(format!("{place}'s own plan {plan:?}"), &own, detectors, all);
    };
    for threads in [2, 4] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            for plan in PLANS {
                let execution = Execution::with_threads(threads).forced(plan);
                let n = if plan == (Plan::Banded { bands: 16 }) {
                    all
                } else {
                    1
                };
                check(
                    format!("{plan:?} in a pool of {threads}"),
                    &execution,
                    &mut detectors,
                    n,
                );
            }
            check_own(format!("the pool of {threads}"), &mut detectors);
            // The default entry points choose the same way.
            assert!(
                detectors[0].detect(gray).unwrap() == want[0],
                "{name}: detect()"
            );
        });
    }
    check_own("the calling thread".into(), &mut detectors);
    // A stream: the same detector (its scratch and helper thread kept) frame after frame.
    let paired = Execution::with_threads(2).forced(Plan::Paired);
    for frame in 0..3 {
        check(format!("paired, frame {frame}"), &paired, &mut detectors, 1);
    }
    eprintln!(
        "{name} {}x{}: {} groups, {} markers, every plan identical",
        gray.width(),
        gray.height(),
        want_groups.len(),
        want[0].markers.len()
    );
}

/// Squares and markers on a noisy, shaded background: contours in every window.
fn synthetic(w: u32, h: u32, seed: u64) -> GrayImage {
    let dictionary = Dictionary::predefined("4x4_50").unwrap();
    let mut state = seed;
    let mut img = GrayImage::from_fn(w, h, |x, y| {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        let shade = 150 + (x * 60 / w.max(1)) as u8 + (y * 40 / h.max(1)) as u8;
        image::Luma([shade.saturating_sub((state >> 58) as u8)])
    });
    let side = (w.min(h) / 5).max(12);
    let mut k = 0;
    for y in (side / 4..h.saturating_sub(side)).step_by((side * 3 / 2) as usize) {
        for x in (side / 4..w.saturating_sub(side)).step_by((side * 3 / 2) as usize) {
            let m = marker_image(dictionary, k % 50, side, 1).unwrap();
            image::imageops::overlay(&mut img, &m, i64::from(x), i64::from(y));
            k += 1;
        }
    }
    img
}

#[test]
fn every_plan_equals_the_serial_plan_on_synthetic_images() {
    let dictionary = Dictionary::predefined("4x4_50").unwrap();
    let params = DetectorParameters::default();
    // Below, between and above the plans' size limits (2^17 and 2^19 pixels), 720p, 1080p.
    for (k, (w, h)) in [
        (97, 61),
        (200, 150),
        (512, 256),
        (640, 480),
        (1024, 512),
        (1280, 720),
        (1920, 1080),
    ]
    .into_iter()
    .enumerate()
    {
        let img = synthetic(w, h, k as u64 + 1);
        check_image(&format!("synthetic {k}"), &img, dictionary, &params);
    }
}

#[test]
fn every_plan_equals_the_serial_plan_with_more_and_wider_windows() {
    // Six windows (workers fewer than windows); windows past the exact kernel's range (the
    // division path) and a constant it does not take.
    let dictionary = Dictionary::predefined("4x4_50").unwrap();
    let img = synthetic(800, 600, 11);
    for (max, step, c) in [(53, 10, 7.0), (163, 40, 7.0), (23, 10, 2.5)] {
        let params = DetectorParameters {
            adaptive_thresh_win_size_max: max,
            adaptive_thresh_win_size_step: step,
            adaptive_thresh_constant: c,
            ..DetectorParameters::default()
        };
        check_image(
            &format!("windows to {max} by {step}, c {c}"),
            &img,
            dictionary,
            &params,
        );
    }
}

#[cfg_attr(
    overcam_missing = "data",
    ignore = "needs the shared photographs (OVERCAM_DATA): bash tests/run.sh"
)]
#[test]
fn every_plan_equals_the_serial_plan_on_the_photos() {
    let Some(data) = common::data_dir() else {
        return;
    };
    let photos = [
        ("kerbaljeb-webcam-aruco-4x4", "aruco_far.jpg", "DICT_4X4_50"),
        (
            "opencv-contrib-aruco-tutorial",
            "img_00.jpg",
            "DICT_6X6_250",
        ),
        (
            "opencv-contrib-aruco-tutorial",
            "choriginal.png",
            "custom:meta/tutorial_dict.yml",
        ),
        (
            "apriltag-nasa-36h11",
            "33369213973_9d9bb4cc96_c.jpg",
            "DICT_APRILTAG_36h11",
        ),
        ("ubiquity-fiducials-5x5", "403.jpg", "DICT_5X5_1000"),
        ("kerbaljeb-webcam-aruco-4x4", "aruco_med.jpg", "DICT_4X4_50"),
        (
            "kerbaljeb-webcam-aruco-4x4",
            "indoor_z1_39m.jpg",
            "DICT_4X4_50",
        ),
    ];
    let params = DetectorParameters::default();
    let mut sizes = Vec::new();
    for (set, file, spec) in photos {
        let path = data.join(set).join(file);
        let gray = overcam::image_io::open_gray(&path)
            .unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
        let dictionary = match spec.strip_prefix("custom:") {
            Some(rel) => Dictionary::load_file(&data.join(set).join(rel)).unwrap(),
            None => Dictionary::predefined(spec).unwrap().clone(),
        };
        sizes.push(gray.dimensions());
        check_image(&format!("{set}/{file}"), &gray, &dictionary, &params);
        if file == "aruco_med.jpg" {
            // 4K, as the benchmarks make it from a 1080p photo.
            assert_eq!(gray.dimensions(), (1920, 1080));
            let big =
                image::imageops::resize(&gray, 3840, 2160, image::imageops::FilterType::Triangle);
            check_image(&format!("{set}/{file} at 4K"), &big, &dictionary, &params);
        }
    }
    for want in [
        (140, 174),
        (640, 480),
        (799, 533),
        (1280, 960),
        (1920, 1080),
    ] {
        assert!(sizes.contains(&want), "no photo of {want:?}: {sizes:?}");
    }
}
