//! IPPE against OpenCV 4.14: `cv2.solvePnPGeneric(SOLVEPNP_IPPE_SQUARE / SOLVEPNP_IPPE)` on
//! OpenCV's own ArUco corners of the shared photos and on random planar point sets, and
//! `cv2.solvePnPRefineLM` from OpenCV's solution 0 (fixtures: `tests/opencv/xc_ippe.py`).
//!
//! Tolerances:
//! - `POSE_REL` = 1e-9: rvec and tvec of both solutions, relative to the vector's norm (the
//!   issue's requirement). The solvers evaluate OpenCV's formulas in OpenCV's order, so the
//!   square variant is bit-identical on every photo and random marker (measured 0); the
//!   planar variant differs only through the homography's null vector (our SVD is not
//!   OpenCV's Jacobi SVD), measured ≤ 1.5e-10 apart from the one case below.
//! - `ERR_REL` = 1e-9: the pixel RMSE of each solution, relative above 1 px, in pixels below.
//! - `PLANAR_ILL_MAX` = 1 solution, `RVEC_ILL_REL` = 5e-8, `ERR_ILL_REL` = 1e-7: at most one
//!   `SOLVEPNP_IPPE` (planar) solution may have an rvec beyond `POSE_REL`; square solutions
//!   get no allowance. Measured: `square218-as-planar` solution 0, rvec 2.95e-8 apart, tvec
//!   identical, error 1.6e-8 apart. Its rotation angle is π − 2.6e-4, where IPPE's
//!   rotation-to-vector formula divides by sin θ and amplifies the homography's last-bit
//!   rounding (H₂₁ differs by 1.4e-13 relative between two correct SVDs). Against the IPPE
//!   answer for the same (double) inputs computed with 60 digits, ours is 1.24e-8 off and
//!   OpenCV's 1.72e-8: neither is more right at 1e-9, ours is the closer (both square solvers,
//!   bit-identical, are 8.1e-10 off).
//! - `GARBAGE_PX` = 3 px: where we reject the corners as degenerate, OpenCV's best pose must
//!   miss them by more than this (the noise is at most 1 px), i.e. OpenCV's answer is no pose.
//! - `REFINE_REL` = 1e-6: our LM against `solvePnPRefineLM` from the same start; both stop on
//!   ε = FLT_EPSILON on the step, so they agree only to about that step size.
//!
//! The measured maxima are printed (`--nocapture`).

use crate::common;

use nalgebra::{Vector2, Vector3};
use overcam::camera::{CameraModel, Distortion, Intrinsics, UndistortMode};
use overcam::pose::{
    refine_pose_lm, solve_planar, solve_square, PoseError, PosePair, RefineCriteria,
};
use std::path::Path;

const POSE_REL: f64 = 1e-9;
const ERR_REL: f64 = 1e-9;
const REFINE_REL: f64 = 1e-6;
const GARBAGE_PX: f64 = 3.0;
const RVEC_ILL_REL: f64 = 5e-8;
const ERR_ILL_REL: f64 = 1e-7;
const PLANAR_ILL_MAX: usize = 1;

/// OpenCV's answer for one solution.
#[derive(Debug, Clone, Copy)]
struct CvSolution {
    rvec: Vector3<f64>,
    tvec: Vector3<f64>,
    err: f64,
}

#[derive(Debug)]
struct Case {
    name: String,
    kind: String,
    square: bool,
    model: CameraModel,
    object: Vec<Vector3<f64>>,
    image: Vec<Vector2<f64>>,
    solutions: Vec<CvSolution>,
    refined: Option<(Vector3<f64>, Vector3<f64>)>,
}

fn read_f64(path: &Path) -> Vec<f64> {
    let bytes =
        std::fs::read(path).unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
    bytes
        .chunks_exact(8)
        .map(|c| f64::from_le_bytes(c.try_into().unwrap()))
        .collect()
}

fn load(dir: &Path) -> Vec<Case> {
    let header = common::read_json(&dir.join("cases.json"));
    let data = read_f64(&dir.join("cases.f64"));
    assert_eq!(data.len() as u64, header["total_f64"].as_u64().unwrap());
    let mut out = Vec::new();
    for c in header["cases"].as_array().unwrap() {
        let n = c["n"].as_u64().unwrap() as usize;
        let nd = c["n_dist"].as_u64().unwrap() as usize;
        let mut at = c["offset"].as_u64().unwrap() as usize;
        let mut take = |k: usize| {
            let s = &data[at..at + k];
            at += k;
            s.to_vec()
        };
        let k = take(4);
        let d = take(nd);
        let model = CameraModel::new(
            Intrinsics::new(k[0], k[1], k[2], k[3], 0.0).unwrap(),
            Distortion::from_coeffs(&d).unwrap(),
        )
        .unwrap();
        let o = take(3 * n);
        let object = o
            .chunks(3)
            .map(|p| Vector3::new(p[0], p[1], p[2]))
            .collect();
        let i = take(2 * n);
        let image = i.chunks(2).map(|p| Vector2::new(p[0], p[1])).collect();
        let solutions = (0..c["solutions"].as_u64().unwrap())
            .map(|_| {
                let s = take(7);
                CvSolution {
                    rvec: Vector3::new(s[0], s[1], s[2]),
                    tvec: Vector3::new(s[3], s[4], s[5]),
                    err: s[6],
                }
            })
            .collect();
        let refined = c["refined"].as_bool().unwrap().then(|| {
            let s = take(6);
            (
                Vector3::new(s[0], s[1], s[2]),
                Vector3::new(s[3], s[4], s[5]),
            )
        });
        out.push(Case {
            name: c["name"].as_str().unwrap().to_string(),
            kind: c["kind"].as_str().unwrap().to_string(),
            square: c["flag"].as_str().unwrap() == "IPPE_SQUARE",
            model,
            object,
            image,
            solutions,
            refined,
        });
    }
    out
}

/// True when the pose puts every object point in front of the camera (we drop the others;
/// OpenCV returns them).
fn in_front(case: &Case, rvec: &Vector3<f64>, tvec: &Vector3<f64>) -> bool {
    let r = overcam::pose::rotation_from_rodrigues(rvec);
    case.object.iter().all(|p| (r * p + tvec).z > 0.0)
}

fn rel(a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    (a - b).norm() / b.norm().max(1e-300)
}

/// Relative above 1 px, absolute (pixels) below: a sub-pixel RMSE moves by the pixel shift
/// of the reprojections, not in proportion to itself.
fn err_rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1.0)
}

fn solve(case: &Case) -> Result<PosePair, overcam::pose::PoseError> {
    if case.square {
        let side = (case.object[1] - case.object[0]).norm();
        solve_square(&case.model, side, &case.image, UndistortMode::OpenCvParity)
    } else {
        solve_planar(
            &case.model,
            &case.object,
            &case.image,
            UndistortMode::OpenCvParity,
        )
    }
}

#[cfg_attr(
    overcam_missing = "opencv:ippe",
    ignore = "needs target/opencv/ippe: bash tests/run.sh"
)]
#[test]
fn ippe_matches_opencv_on_photos_and_random_planes() {
    let Some(dir) = common::opencv_dir("ippe") else {
        return;
    };
    let cases = load(&dir);
    assert!(cases.len() > 1000, "only {} cases", cases.len());
    let mut worst_pose = (0.0f64, String::new());
    let mut worst_err = (0.0f64, String::new());
    let mut compared = [0usize; 2]; // photo, random
    let mut failures = Vec::new();
    let mut dropped = 0;
    let mut rejected = Vec::new();
    let (mut total, mut ill) = (0usize, 0usize);
    // Worst pose difference within POSE_REL: photo squares, random squares, random planar.
    let mut worst_ok = [0.0f64; 3];
    for case in &cases {
        let ours = solve(case);
        let front: Vec<CvSolution> = case
            .solutions
            .iter()
            .copied()
            .filter(|s| in_front(case, &s.rvec, &s.tvec))
            .collect();
        dropped += case.solutions.len() - front.len();
        if front.is_empty() {
            assert!(ours.is_err(), "{}: OpenCV found no pose, we did", case.name);
            continue;
        }
        let pair = match ours {
            Ok(p) => p,
            // A quadrilateral that is not convex after undistortion (a tiny, nearly edge-on
            // marker with noise): OpenCV returns poses that do not fit the corners.
            Err(PoseError::DegenerateHomography { .. }) if front[0].err > GARBAGE_PX => {
                rejected.push(format!(
                    "{} (OpenCV's error {:.1} px)",
                    case.name, front[0].err
                ));
                continue;
            }
            Err(e) => panic!(
                "{}: OpenCV solved it ({:?}), we failed: {e}",
                case.name, case.solutions
            ),
        };
        let mine: Vec<_> = pair.solutions().copied().collect();
        assert_eq!(
            mine.len(),
            front.len(),
            "{}: {} solutions, OpenCV {} in front of the camera ({:?} vs {:?})",
            case.name,
            mine.len(),
            front.len(),
            mine,
            case.solutions
        );
        compared[(case.kind == "random") as usize] += 1;
        for (k, (m, cv)) in mine.iter().zip(&front).enumerate() {
            let dr = rel(&m.rvec, &cv.rvec);
            let dt = rel(&m.tvec, &cv.tvec);
            let dp = dr.max(dt);
            total += 1;
            if dr > POSE_REL {
                if case.square {
                    failures.push(format!(
                        "{} solution {k}: square rvec beyond {POSE_REL:e}: ours {:?}, OpenCV {:?} (rel {dr:e})",
                        case.name,
                        m.rvec.as_slice(),
                        cv.rvec.as_slice()
                    ));
                }
                ill += 1;
                let theta = cv.rvec.norm();
                println!(
                    "beyond POSE_REL: {} solution {k}: rvec rel {dr:e}, tvec rel {dt:e}, |rvec| {theta} (pi - |rvec| = {:e}); ours {:?}, OpenCV {:?}",
                    case.name,
                    std::f64::consts::PI - theta,
                    m.rvec.as_slice(),
                    cv.rvec.as_slice()
                );
            }
            let de = err_rel(m.reprojection_error_px, cv.err);
            let kind = match (case.kind == "random", case.square) {
                (false, _) => 0,
                (true, true) => 1,
                (true, false) => 2,
            };
            if dr <= POSE_REL {
                worst_ok[kind] = worst_ok[kind].max(dp);
            }
            if dp > worst_pose.0 {
                worst_pose = (dp, format!("{} solution {k}", case.name));
            }
            if de > worst_err.0 {
                worst_err = (de, format!("{} solution {k}", case.name));
            }
            if dr > RVEC_ILL_REL
                || dt > POSE_REL
                || de > ERR_ILL_REL
                || (dr <= POSE_REL && de > ERR_REL)
            {
                let r = overcam::pose::rotation_from_rodrigues(&cv.rvec);
                let ray = cv.tvec.normalize();
                let view = r.column(0).dot(&ray).abs().min(r.column(1).dot(&ray).abs());
                failures.push(format!(
                    "{} solution {k} (min b {view:e}, tvec rel {:e}): ours rvec {:?} tvec {:?} err {:e}; OpenCV rvec {:?} tvec {:?} err {:e} (pose rel {dp:e}, err rel {de:e})",
                    case.name, rel(&m.tvec, &cv.tvec), m.rvec.as_slice(), m.tvec.as_slice(), m.reprojection_error_px,
                    cv.rvec.as_slice(), cv.tvec.as_slice(), cv.err
                ));
            }
        }
    }
    println!(
        "IPPE vs OpenCV: {} photo markers, {} random cases; max pose rel diff {:e} ({}), max error rel diff {:e} ({}); {dropped} OpenCV solutions behind the camera (dropped by us); rejected as degenerate: {:?}",
        compared[0], compared[1], worst_pose.0, worst_pose.1, worst_err.0, worst_err.1, rejected
    );
    println!(
        "rvec beyond {POSE_REL:e}: {ill} of {total} solutions; max pose rel diff of the others: photos {:e}, random squares {:e}, random planar {:e}",
        worst_ok[0], worst_ok[1], worst_ok[2]
    );
    assert!(rejected.len() <= 5, "too many rejected: {rejected:?}");
    assert!(
        ill <= PLANAR_ILL_MAX,
        "{ill} of {total} rvecs beyond {POSE_REL:e}"
    );
    assert!(
        failures.is_empty(),
        "{} mismatches:\n{}",
        failures.len(),
        failures.join("\n")
    );
    assert!(compared[0] > 100 && compared[1] > 800);
}

#[cfg_attr(
    overcam_missing = "opencv:ippe",
    ignore = "needs target/opencv/ippe: bash tests/run.sh"
)]
#[test]
fn lm_refinement_matches_solvepnp_refine_lm() {
    let Some(dir) = common::opencv_dir("ippe") else {
        return;
    };
    let cases = load(&dir);
    let mut worst = (0.0f64, String::new());
    let mut worst_err_ratio: f64 = 0.0;
    let mut n = 0;
    let mut behind = 0;
    for case in &cases {
        let (Some(cv0), Some((rr, rt))) = (case.solutions.first(), case.refined) else {
            continue;
        };
        if !in_front(case, &cv0.rvec, &cv0.tvec) || !in_front(case, &rr, &rt) {
            behind += 1;
            continue;
        }
        let ours = refine_pose_lm(
            &case.model,
            &case.object,
            &case.image,
            &cv0.rvec,
            &cv0.tvec,
            &RefineCriteria::default(),
        )
        .unwrap_or_else(|e| panic!("{}: {e}", case.name));
        let d = rel(&ours.solution.rvec, &rr).max(rel(&ours.solution.tvec, &rt));
        let cv_err = overcam::camera::project_points(&case.model, &rr, &rt, &case.object)
            .map(|p| {
                let s: f64 = p
                    .iter()
                    .zip(&case.image)
                    .map(|(a, b)| (a - b).norm_squared())
                    .sum();
                (s / (2 * p.len()) as f64).sqrt()
            })
            .unwrap();
        worst_err_ratio =
            worst_err_ratio.max(ours.solution.reprojection_error_px / cv_err.max(1e-12));
        if d > worst.0 {
            worst = (d, case.name.clone());
        }
        assert!(
            d <= REFINE_REL,
            "{}: ours rvec {:?} tvec {:?} ({} iterations, err {:e}); OpenCV rvec {:?} tvec {:?} (err {cv_err:e}); rel {d:e}",
            case.name,
            ours.solution.rvec.as_slice(),
            ours.solution.tvec.as_slice(),
            ours.iterations,
            ours.solution.reprojection_error_px,
            rr.as_slice(),
            rt.as_slice()
        );
        n += 1;
    }
    println!(
        "LM refinement vs solvePnPRefineLM on {n} cases: max pose rel diff {:e} ({}), max our/OpenCV RMSE ratio {worst_err_ratio:.9}; {behind} skipped (OpenCV's start or result behind the camera)",
        worst.0, worst.1
    );
    assert!(n > 1000);
}
