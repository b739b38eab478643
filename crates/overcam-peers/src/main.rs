//! overcam against its Rust peers `kornia-apriltag` and `kornia-3d` (0.2.0, dev-dependencies
//! only): AprilTag 36h11 detection on the `apriltag-nasa-36h11` photos and on the apriltag_36h11
//! views of `crates/overcam-tools/src/bin/render_views.rs`, and square-marker pose on the 1000 synthetic markers of
//! `crates/overcam-tools/src/bin/bench_pose.rs`. Prints a markdown section and writes the same numbers as JSON.
//!
//! ```text
//! cargo run --release -p overcam-peers -- --data DIR --json FILE
//!     [--renders target/renders] [--opencv target/opencv] [--runs 5] [--seconds 0.5]
//! ```
//!
//! Conventions (measured on the renders, printed with the results): kornia-apriltag's
//! `quad.corners` stay in quad-fitting order (clockwise in the image, first corner set by the
//! image geometry, not by the tag), so they do not identify the tag's corners; its decoded
//! rotation is in `quad.homography` (tag square [−1, 1]² → pixels). This example projects the
//! tag-frame corners ([`TAG_FRAME_CORNERS`]) and maps them onto OpenCV's order (clockwise from
//! the marker's top-left) with [`KORNIA_TO_OPENCV`]: `opencv[i] = tag[(i + 2) % 4]`, i.e.
//! OpenCV's top-left is AprilTag's (+1, +1). Its coordinates are the AprilTag C library's, with
//! pixel centres at +0.5; OpenCV's are at integers, so [`KORNIA_OFFSET_PX`] is subtracted.
//! Ids agree: OpenCV's `DICT_APRILTAG_36h11` id k is AprilTag's tag36h11 id k.
//!
//! Timing: median of `--runs` calls per image (after one warm-up), then the median over
//! images; overcam and kornia are timed interleaved image by image, in a rayon pool of 1
//! thread and in rayon's default pool (kornia parallelises with rayon too: threshold tile
//! rows, union-find strips, quad fitting and decoding run in the current pool).

use anyhow::{bail, Context, Result};
use image::GrayImage;
use kornia_3d::pnp::epnp::solve_epnp;
use kornia_3d::pnp::{EPnPParams, LMRefineParams};
use kornia_3d::pose::estimate_planar_pose;
use kornia_algebra::{Mat3AF32, Vec2F32, Vec2F64, Vec3AF32, Vec3F64};
use kornia_apriltag::family::TagFamilyKind;
use kornia_apriltag::{AprilTagDecoder, DecodeTagsConfig};
use nalgebra::{Matrix3, Point2, Rotation3, Vector2, Vector3};
use overcam::aruco::{CornerRefine, Detector, DetectorParameters, Dictionary};
use overcam::camera::{undistort_points, CameraModel, UndistortMode};
use overcam::pose::{marker_object_points, refine_pair, solve_square, RefineCriteria};
use overcam_sim::SimRng;
use serde_json::{json, Value};
use std::collections::{BTreeMap, HashMap};
use std::fmt::Write as _;
use std::hint::black_box;
use std::path::{Path, PathBuf};
use std::time::Instant;

use overcam_tools::pose_markers;

/// Four corners in pixels.
type Quad = [Point2<f64>; 4];

/// A detection belongs to a reference marker when its mean corner distance (best corner
/// order) is at most this fraction of the reference's mean side (as `tests/detect_truth.rs`).
const MATCH_FRACTION: f64 = 0.25;

/// The tag-frame points whose images are a kornia detection's corners, in the order this
/// example reports them (kornia's homography maps the tag square [−1, 1]² to pixels).
const TAG_FRAME_CORNERS: [(f32, f32); 4] = [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)];

/// Those corners mapped onto OpenCV's order, measured on the renders (every kornia detection on
/// a truth marker wants this one map): AprilTag's tag frame is OpenCV's marker turned by 180°.
const KORNIA_TO_OPENCV: CornerMap = CornerMap {
    shift: 2,
    reversed: false,
};

/// kornia's (AprilTag C's) pixel-centre convention: its coordinates minus this are OpenCV's.
const KORNIA_OFFSET_PX: f64 = 0.5;

/// Side of the pose-benchmark markers, metres (as `crates/overcam-tools/src/bin/bench_pose.rs`).
const POSE_SIDE_M: f64 = pose_markers::SIDE_M;

/// Orthogonal-iteration steps of kornia's planar pose (what its in-tree callers pass).
const PLANAR_ITERS: usize = 50;

/// A corner permutation: `mapped[i] = detected[index(i)]`, a cyclic shift in either winding.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
struct CornerMap {
    shift: usize,
    reversed: bool,
}

impl CornerMap {
    const IDENTITY: CornerMap = CornerMap {
        shift: 0,
        reversed: false,
    };

    fn all() -> impl Iterator<Item = CornerMap> {
        (0..8).map(|k| CornerMap {
            shift: k % 4,
            reversed: k >= 4,
        })
    }

    fn index(self, i: usize) -> usize {
        if self.reversed {
            (self.shift + 4 - i) % 4
        } else {
            (self.shift + i) % 4
        }
    }

    fn apply(self, q: &Quad) -> Quad {
        std::array::from_fn(|i| q[self.index(i)])
    }

    fn label(self) -> String {
        let order: Vec<String> = (0..4).map(|i| self.index(i).to_string()).collect();
        format!("opencv[0..4] = detected[{}]", order.join(", "))
    }
}

fn mean_dist(a: &Quad, b: &Quad) -> f64 {
    (0..4).map(|i| (a[i] - b[i]).norm()).sum::<f64>() / 4.0
}

fn mean_side(q: &Quad) -> f64 {
    (0..4).map(|i| (q[(i + 1) % 4] - q[i]).norm()).sum::<f64>() / 4.0
}

/// The corner permutation of `detected` closest to `reference`, and its mean corner distance.
fn best_map(detected: &Quad, reference: &Quad) -> (CornerMap, f64) {
    CornerMap::all()
        .map(|m| (m, mean_dist(&m.apply(detected), reference)))
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .unwrap_or((CornerMap::IDENTITY, f64::INFINITY))
}

/// kornia-apriltag's corners in OpenCV's order and pixel convention.
fn kornia_to_opencv(q: &Quad) -> Quad {
    KORNIA_TO_OPENCV
        .apply(q)
        .map(|p| Point2::new(p.x - KORNIA_OFFSET_PX, p.y - KORNIA_OFFSET_PX))
}

/// One detection: id and corners (the detector's own order and convention).
#[derive(Debug, Clone)]
struct Det {
    id: u32,
    corners: Quad,
}

fn quad_from_json(v: &Value) -> Option<Quad> {
    let a = v.as_array()?;
    if a.len() != 4 {
        return None;
    }
    let mut q = [Point2::origin(); 4];
    for (i, p) in a.iter().enumerate() {
        q[i] = Point2::new(p.get(0)?.as_f64()?, p.get(1)?.as_f64()?);
    }
    Some(q)
}

fn dets_from_json(v: &Value) -> Vec<Det> {
    v.as_array()
        .map(|a| {
            a.iter()
                .filter_map(|d| {
                    Some(Det {
                        id: d["id"].as_u64()? as u32,
                        corners: quad_from_json(&d["corners"])?,
                    })
                })
                .collect()
        })
        .unwrap_or_default()
}

/// Detections of one mode of the decode fixture (`{"ids": [...], "corners": [...]}`).
fn fixture_dets(mode: &Value) -> Vec<Det> {
    let ids = mode["ids"].as_array().into_iter().flatten();
    let corners = mode["corners"].as_array().into_iter().flatten();
    ids.zip(corners)
        .filter_map(|(i, c)| {
            Some(Det {
                id: i.as_u64()? as u32,
                corners: quad_from_json(c)?,
            })
        })
        .collect()
}

/// Greedy one-to-one matching of `a` onto `b` (same id, corners within [`MATCH_FRACTION`] of
/// the side in the best order): the number matched and the mean corner distances of the pairs
/// (best order) and their mean signed offset `a − b` (pixels).
fn agreement(a: &[Det], b: &[Det]) -> (usize, Vec<f64>, Vector2<f64>) {
    let mut used = vec![false; b.len()];
    let mut dists = Vec::new();
    let mut offset = Vector2::zeros();
    for d in a {
        let best = b
            .iter()
            .enumerate()
            .filter(|(j, r)| !used[*j] && r.id == d.id)
            .map(|(j, r)| (j, best_map(&d.corners, &r.corners)))
            .min_by(|x, y| x.1 .1.total_cmp(&y.1 .1));
        if let Some((j, (map, dist))) = best {
            if dist <= MATCH_FRACTION * mean_side(&b[j].corners) {
                used[j] = true;
                dists.push(dist);
                let m = map.apply(&d.corners);
                offset += (0..4).map(|i| m[i] - b[j].corners[i]).sum::<Vector2<f64>>() / 4.0;
            }
        }
    }
    let n = dists.len();
    (n, dists, offset / n.max(1) as f64)
}

/// Median of `runs` timings of `f` (milliseconds), after one untimed warm-up call.
fn median_ms(runs: usize, mut f: impl FnMut()) -> f64 {
    f();
    let mut t: Vec<f64> = (0..runs)
        .map(|_| {
            let start = Instant::now();
            f();
            start.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    median(&mut t)
}

fn median(v: &mut [f64]) -> f64 {
    quantile(v, 0.5)
}

/// Linear-interpolated quantile; NaN for an empty slice.
fn quantile(v: &mut [f64], q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let x = (v.len() - 1) as f64 * q;
    let (lo, hi) = (x.floor() as usize, x.ceil() as usize);
    v[lo] + (v[hi] - v[lo]) * (x - lo as f64)
}

fn mean(v: &[f64]) -> f64 {
    if v.is_empty() {
        f64::NAN
    } else {
        v.iter().sum::<f64>() / v.len() as f64
    }
}

/// The three detectors under test.
struct Detectors {
    none: Detector,
    subpix: Detector,
    kornia: HashMap<(usize, usize), AprilTagDecoder>,
}

impl Detectors {
    fn new() -> Result<Self> {
        let dict = Dictionary::predefined("apriltag_36h11")?;
        let params = DetectorParameters::default();
        let mut sub = params.clone();
        sub.corner_refinement_method = CornerRefine::Subpix;
        Ok(Self {
            none: Detector::new(dict.clone(), params)?,
            subpix: Detector::new(dict.clone(), sub)?,
            kornia: HashMap::new(),
        })
    }

    fn overcam(det: &mut Detector, gray: &GrayImage) -> Result<Vec<Det>> {
        Ok(det
            .detect(gray)?
            .markers
            .iter()
            .map(|m| Det {
                id: m.id,
                corners: m.corners.map(|p| Point2::new(p.x, p.y)),
            })
            .collect())
    }

    /// kornia-apriltag with its default configuration for tag36h11 (one decoder per size).
    fn kornia(&mut self, img: &KImage) -> Result<Vec<Det>> {
        let size = img.size();
        let dec = match self.kornia.entry((size.width, size.height)) {
            std::collections::hash_map::Entry::Occupied(e) => e.into_mut(),
            std::collections::hash_map::Entry::Vacant(e) => {
                let config = DecodeTagsConfig::new(vec![TagFamilyKind::Tag36H11])?;
                e.insert(AprilTagDecoder::new(config, size)?)
            }
        };
        let found = dec.decode(img)?;
        dec.clear();
        // `quad.corners` keep the quad-fitting order (image-based, not the tag's orientation);
        // the decoded rotation lives in `quad.homography` (tag frame → pixels). Projecting the
        // tag-frame corners gives the tag's own order, as the AprilTag C library does.
        Ok(found
            .iter()
            .map(|d| Det {
                id: u32::from(d.id),
                corners: TAG_FRAME_CORNERS.map(|(x, y)| {
                    let c = d.quad.homography_project(x, y);
                    Point2::new(f64::from(c.x), f64::from(c.y))
                }),
            })
            .collect())
    }
}

type KImage = kornia_image::Image<u8, 1>;

fn to_kornia(gray: &GrayImage) -> Result<KImage> {
    let size = kornia_image::ImageSize {
        width: gray.width() as usize,
        height: gray.height() as usize,
    };
    Ok(KImage::new(size, gray.as_raw().clone())?)
}

/// One image with all detectors' results and per-pool timings (ms).
struct ImageRun {
    name: String,
    none: Vec<Det>,
    subpix: Vec<Det>,
    kornia_raw: Vec<Det>,
    /// [pool][detector] with detectors none, subpix, kornia.
    ms: Vec<[f64; 3]>,
}

/// Detects and times every image in each pool (1 thread, then rayon's default).
fn run_images(
    images: &[(String, GrayImage)],
    runs: usize,
    pools: &[rayon::ThreadPool],
) -> Result<Vec<ImageRun>> {
    let mut dets = Detectors::new()?;
    let mut out = Vec::new();
    for (name, gray) in images {
        let kimg = to_kornia(gray)?;
        let none = Detectors::overcam(&mut dets.none, gray)?;
        let subpix = Detectors::overcam(&mut dets.subpix, gray)?;
        let kornia_raw = dets.kornia(&kimg)?;
        let mut ms = Vec::new();
        for pool in pools {
            let t = pool.install(|| {
                let a = median_ms(runs, || {
                    black_box(dets.none.detect(black_box(gray)).ok());
                });
                let b = median_ms(runs, || {
                    black_box(dets.subpix.detect(black_box(gray)).ok());
                });
                let c = median_ms(runs, || {
                    black_box(dets.kornia(black_box(&kimg)).ok());
                });
                [a, b, c]
            });
            ms.push(t);
        }
        out.push(ImageRun {
            name: name.clone(),
            none,
            subpix,
            kornia_raw,
            ms,
        });
    }
    Ok(out)
}

fn load_gray(path: &Path) -> Result<GrayImage> {
    Ok(image::open(path)
        .with_context(|| format!("decoding {}", path.display()))?
        .to_luma8())
}

/// The AprilTag C library's corners of one photo (`id, (x y) x4` per line).
fn apriltag_c_truth(path: &Path) -> Result<Vec<Det>> {
    let text = std::fs::read_to_string(path).with_context(|| format!("{}", path.display()))?;
    let mut out = Vec::new();
    for line in text.lines().filter(|l| !l.trim().is_empty()) {
        let nums: Vec<f64> = line
            .split(|c: char| c == ',' || c == '(' || c == ')' || c.is_whitespace())
            .filter(|s| !s.is_empty())
            .map(str::parse)
            .collect::<Result<_, _>>()
            .with_context(|| format!("parsing {line:?}"))?;
        if nums.len() != 9 {
            bail!("{}: expected id and 4 corners in {line:?}", path.display());
        }
        out.push(Det {
            id: nums[0] as u32,
            corners: std::array::from_fn(|i| Point2::new(nums[1 + 2 * i], nums[2 + 2 * i])),
        });
    }
    Ok(out)
}

fn kornia_cv(d: &[Det]) -> Vec<Det> {
    d.iter()
        .map(|k| Det {
            id: k.id,
            corners: kornia_to_opencv(&k.corners),
        })
        .collect()
}

fn fmt_offset(o: &Vector2<f64>) -> String {
    format!("({:+.2}, {:+.2})", o.x, o.y)
}

/// The photo part: counts, timings and agreement with OpenCV and the AprilTag C library.
fn photos(
    data: &Path,
    opencv: &Path,
    runs: usize,
    pools: &[rayon::ThreadPool],
    md: &mut String,
) -> Result<Value> {
    let set = data.join("apriltag-nasa-36h11");
    let meta: Value = serde_json::from_str(
        &std::fs::read_to_string(set.join("set.json")).context("apriltag-nasa-36h11/set.json")?,
    )?;
    let mut names: Vec<String> = meta["images"]
        .as_object()
        .context("set.json: images")?
        .keys()
        .cloned()
        .collect();
    names.sort();
    let images: Vec<(String, GrayImage)> = names
        .iter()
        .map(|n| Ok((n.clone(), load_gray(&set.join(n))?)))
        .collect::<Result<_>>()?;
    // OpenCV's detections of the same photos, if the decode fixture exists.
    let mut cv: BTreeMap<String, (Vec<Det>, Vec<Det>)> = BTreeMap::new();
    if let Ok(text) = std::fs::read_to_string(opencv.join("decode/images.json")) {
        let v: Value = serde_json::from_str(&text)?;
        for e in v.as_array().into_iter().flatten() {
            if e["set"] == "apriltag-nasa-36h11" {
                let name = e["name"].as_str().unwrap_or_default().to_string();
                cv.insert(name, (fixture_dets(&e["none"]), fixture_dets(&e["subpix"])));
            }
        }
    }
    let runs_out = run_images(&images, runs, pools)?;
    let threads: Vec<usize> = pools.iter().map(|p| p.current_num_threads()).collect();
    let _ = writeln!(
        md,
        "### Detection: `apriltag-nasa-36h11` photos ({} × 799x533 JPEG, all tags id 0)\n",
        images.len()
    );
    let _ = writeln!(
        md,
        "Per image: tags found by each detector; `a∩b` = detections of a matched one-to-one to b \
         (same id, mean corner distance ≤ {MATCH_FRACTION} side in the best corner order). \
         AprilTag C = the library's regression corners shipped with the set; OpenCV = \
         `target/opencv/decode` (refine none). Times: median of {runs} runs, ms; \
         T1 = 1 thread, T{} = rayon's default pool.\n",
        threads.last().copied().unwrap_or(1)
    );
    let _ = writeln!(
        md,
        "| image | overcam ms T1 / T{t} | subpix ms T1 / T{t} | kornia ms T1 / T{t} | overcam | kornia | OpenCV | AprilTag C | overcam∩OpenCV | kornia∩OpenCV | kornia∩overcam | overcam∩C | kornia∩C |",
        t = threads.last().copied().unwrap_or(1)
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    let mut json_images = Vec::new();
    let mut kc_dists = Vec::new();
    let mut kc_offsets = Vec::new();
    let mut sc_offsets = Vec::new();
    for r in &runs_out {
        let c_truth = apriltag_c_truth(
            &set.join("apriltag_groundtruth")
                .join(r.name.replace(".jpg", ".txt")),
        )
        .unwrap_or_default();
        let kcv = kornia_cv(&r.kornia_raw);
        let (cv_none, _) = cv.get(&r.name).cloned().unwrap_or_default();
        let have_cv = cv.contains_key(&r.name);
        let (o_cv, _, _) = agreement(&r.none, &cv_none);
        let (k_cv, _, _) = agreement(&kcv, &cv_none);
        let (k_o, _, _) = agreement(&kcv, &r.none);
        let (o_c, _, _) = agreement(&r.none, &c_truth);
        // kornia against C in their shared (raw) convention.
        let (k_c, d, off) = agreement(&r.kornia_raw, &c_truth);
        let (_, _, soff) = agreement(&r.subpix, &c_truth);
        kc_dists.extend(d);
        kc_offsets.push(off);
        sc_offsets.push(soff);
        let cvs = |n: usize| {
            if have_cv {
                n.to_string()
            } else {
                "-".into()
            }
        };
        let ms = |k: usize| {
            r.ms.iter()
                .map(|t| format!("{:.2}", t[k]))
                .collect::<Vec<_>>()
                .join(" / ")
        };
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            r.name,
            ms(0),
            ms(1),
            ms(2),
            r.none.len(),
            r.kornia_raw.len(),
            cvs(cv_none.len()),
            c_truth.len(),
            cvs(o_cv),
            cvs(k_cv),
            k_o,
            o_c,
            k_c
        );
        json_images.push(json!({
            "image": r.name,
            "ms": r.ms.iter().zip(&threads).map(|(t, n)| json!({
                "threads": n, "overcam": t[0], "overcam_subpix": t[1], "kornia": t[2]})).collect::<Vec<_>>(),
            "found": {"overcam": r.none.len(), "overcam_subpix": r.subpix.len(),
                      "kornia": r.kornia_raw.len(),
                      "opencv": if have_cv { json!(cv_none.len()) } else { Value::Null },
                      "apriltag_c": c_truth.len()},
            "ids": {"overcam": r.none.iter().map(|d| d.id).collect::<Vec<_>>(),
                    "kornia": r.kornia_raw.iter().map(|d| d.id).collect::<Vec<_>>()},
            "matched": {"overcam_opencv": if have_cv { json!(o_cv) } else { Value::Null },
                        "kornia_opencv": if have_cv { json!(k_cv) } else { Value::Null },
                        "kornia_overcam": k_o, "overcam_apriltag_c": o_c, "kornia_apriltag_c": k_c},
        }));
    }
    let kc_median = median(&mut kc_dists.clone());
    let _ = writeln!(
        md,
        "\nkornia against the AprilTag C corners (same convention, no mapping): median mean-corner \
         distance {kc_median:.3} px over {} matched tags, mean signed offset per image {}; \
         overcam subpix minus C: {} (≈ −0.5 px = C's +0.5 pixel-centre convention).\n",
        kc_dists.len(),
        kc_offsets.iter().map(fmt_offset).collect::<Vec<_>>().join(", "),
        sc_offsets.iter().map(fmt_offset).collect::<Vec<_>>().join(", "),
    );
    Ok(json!({
        "images": json_images,
        "kornia_vs_apriltag_c_median_px": kc_median,
        "kornia_vs_apriltag_c_offset_px": kc_offsets.iter().map(|o| [o.x, o.y]).collect::<Vec<_>>(),
        "overcam_subpix_vs_apriltag_c_offset_px": sc_offsets.iter().map(|o| [o.x, o.y]).collect::<Vec<_>>(),
    }))
}

/// Scores of one detector against the render truth.
#[derive(Default)]
struct Score {
    expected: usize,
    hits: usize,
    wrong: usize,
    false_positives: usize,
    false_positives_empty: usize,
    errors: Vec<f64>,
}

impl Score {
    /// Scores `dets` (OpenCV order and convention) of one image against its truth markers
    /// `(id, corners, expected)`.
    fn add(&mut self, dets: &[Det], truth: &[(u32, Quad, bool)], empty: bool) {
        self.expected += truth.iter().filter(|t| t.2).count();
        let mut hit = vec![false; truth.len()];
        for d in dets {
            let near = truth
                .iter()
                .enumerate()
                .map(|(j, t)| (j, best_map(&d.corners, &t.1)))
                .filter(|(j, (_, dist))| *dist <= MATCH_FRACTION * mean_side(&truth[*j].1))
                .min_by(|a, b| a.1 .1.total_cmp(&b.1 .1));
            match near {
                Some((j, (map, _))) if truth[j].0 == d.id && map == CornerMap::IDENTITY => {
                    if hit[j] {
                        self.false_positives += 1;
                    } else {
                        hit[j] = true;
                        if truth[j].2 {
                            self.hits += 1;
                            self.errors
                                .extend((0..4).map(|i| (d.corners[i] - truth[j].1[i]).norm()));
                        }
                    }
                }
                Some(_) => self.wrong += 1,
                None => {
                    self.false_positives += 1;
                    if empty {
                        self.false_positives_empty += 1;
                    }
                }
            }
        }
    }

    fn recall(&self) -> f64 {
        self.hits as f64 / self.expected.max(1) as f64
    }

    fn json(&self) -> Value {
        json!({
            "expected": self.expected, "hits": self.hits, "recall": self.recall(),
            "wrong_ids_or_order": self.wrong, "false_positives": self.false_positives,
            "false_positives_marker_free": self.false_positives_empty,
            "corner_error_mean_px": mean(&self.errors),
            "corner_error_median_px": median(&mut self.errors.clone()),
        })
    }
}

/// The render part: recall, corner error and timing against the ground truth.
fn renders(
    dir: &Path,
    opencv: &Path,
    runs: usize,
    pools: &[rayon::ThreadPool],
    md: &mut String,
) -> Result<Value> {
    let truth: Value = serde_json::from_str(
        &std::fs::read_to_string(dir.join("truth.json")).with_context(|| {
            format!(
                "{}/truth.json (cargo run --release -p overcam-tools --bin render_views)",
                dir.display()
            )
        })?,
    )?;
    let cv: Option<Value> = std::fs::read_to_string(opencv.join("renders/detections.json"))
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok());
    let cv_by_file: HashMap<String, &Value> = cv
        .as_ref()
        .and_then(|v| v["images"].as_array())
        .into_iter()
        .flatten()
        .filter_map(|e| Some((e["file"].as_str()?.to_string(), e)))
        .collect();
    let mut images = Vec::new();
    let mut truths = Vec::new();
    for e in truth["images"].as_array().context("truth.json: images")? {
        if e["dictionary"] != "apriltag_36h11" {
            continue;
        }
        let file = e["file"].as_str().context("truth.json: file")?.to_string();
        let markers: Vec<(u32, Quad, bool)> = e["markers"]
            .as_array()
            .into_iter()
            .flatten()
            .filter_map(|m| {
                Some((
                    m["id"].as_u64()? as u32,
                    quad_from_json(&m["corners"])?,
                    m["expected"].as_bool()?,
                ))
            })
            .collect();
        images.push((file.clone(), load_gray(&dir.join(&file))?));
        truths.push(markers);
    }
    let runs_out = run_images(&images, runs, pools)?;
    let threads: Vec<usize> = pools.iter().map(|p| p.current_num_threads()).collect();

    // The corner order and offset kornia's raw corners need, from every detection that lies
    // on a truth marker.
    let mut maps: BTreeMap<CornerMap, usize> = BTreeMap::new();
    let mut offsets = Vec::new();
    let mut names = [
        "overcam",
        "overcam subpix",
        "kornia-apriltag",
        "kornia, no offset",
    ]
    .map(|_| Score::default());
    let mut cv_scores = [Score::default(), Score::default()];
    let mut empty_images = 0;
    for (r, t) in runs_out.iter().zip(&truths) {
        let empty = t.is_empty();
        empty_images += usize::from(empty);
        for d in &r.kornia_raw {
            for m in t {
                let (map, dist) = best_map(&d.corners, &m.1);
                if dist <= MATCH_FRACTION * mean_side(&m.1) && d.id == m.0 {
                    *maps.entry(map).or_default() += 1;
                    let q = map.apply(&d.corners);
                    offsets.push((0..4).map(|i| q[i] - m.1[i]).sum::<Vector2<f64>>() / 4.0);
                }
            }
        }
        let kcv = kornia_cv(&r.kornia_raw);
        let k_no_offset: Vec<Det> = r
            .kornia_raw
            .iter()
            .map(|d| Det {
                id: d.id,
                corners: KORNIA_TO_OPENCV.apply(&d.corners),
            })
            .collect();
        names[0].add(&r.none, t, empty);
        names[1].add(&r.subpix, t, empty);
        names[2].add(&kcv, t, empty);
        names[3].add(&k_no_offset, t, empty);
        if let Some(c) = cv_by_file.get(&r.name) {
            cv_scores[0].add(&dets_from_json(&c["none"]), t, empty);
            cv_scores[1].add(&dets_from_json(&c["subpix"]), t, empty);
        }
    }
    let n_off = offsets.len().max(1) as f64;
    let offset = offsets.iter().sum::<Vector2<f64>>() / n_off;
    let tmed = |k: usize, p: usize| {
        let mut v: Vec<f64> = runs_out.iter().map(|r| r.ms[p][k]).collect();
        median(&mut v)
    };
    let tlast = threads.last().copied().unwrap_or(1);
    let _ = writeln!(
        md,
        "### Detection: rendered apriltag_36h11 views (`{}`: {} images, {} of them marker-free; \
         {} expected markers)\n",
        dir.display(),
        images.len(),
        empty_images,
        names[0].expected
    );
    let _ = writeln!(
        md,
        "Hit = same id, corners in OpenCV's order within {MATCH_FRACTION} side of the truth; \
         recall over the expected markers (fully visible, 5 px inside). Corner error = \
         Euclidean distance to the exact outer corners of the black square, hits only. \
         Times: median over images of the per-image median of {runs} runs.\n"
    );
    let _ = writeln!(
        md,
        "| detector | ms/image T1 | ms/image T{tlast} | recall | hits | wrong id/order | false pos. (marker-free) | corner err mean / median px |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|---|---|");
    let row = |md: &mut String, name: &str, t: Option<usize>, s: &Score| {
        let (a, b) = match t {
            Some(k) => (
                format!("{:.2}", tmed(k, 0)),
                format!("{:.2}", tmed(k, threads.len() - 1)),
            ),
            None => ("-".into(), "-".into()),
        };
        let _ = writeln!(
            md,
            "| {name} | {a} | {b} | {:.3} | {}/{} | {} | {} ({}) | {:.3} / {:.3} |",
            s.recall(),
            s.hits,
            s.expected,
            s.wrong,
            s.false_positives,
            s.false_positives_empty,
            mean(&s.errors),
            median(&mut s.errors.clone())
        );
    };
    row(md, "overcam (refine none)", Some(0), &names[0]);
    row(md, "overcam subpix", Some(1), &names[1]);
    row(md, "kornia-apriltag (mapped, −0.5 px)", Some(2), &names[2]);
    row(
        md,
        "kornia-apriltag (mapped, raw coordinates)",
        Some(2),
        &names[3],
    );
    if !cv_by_file.is_empty() {
        row(md, "OpenCV 4.14 refine none (fixture)", None, &cv_scores[0]);
        row(md, "OpenCV 4.14 subpix (fixture)", None, &cv_scores[1]);
    }
    let map_text: Vec<String> = maps
        .iter()
        .map(|(m, n)| format!("{} ×{n}", m.label()))
        .collect();
    let _ = writeln!(
        md,
        "\nkornia corner order found on the renders (best permutation against the truth, per \
         detection): {}; mean signed offset kornia − truth after the mapping {} px (its pixel \
         centres are at +0.5).\n",
        map_text.join("; "),
        fmt_offset(&offset)
    );
    let ms_json = |p: usize| {
        json!({"threads": threads[p], "overcam": tmed(0, p), "overcam_subpix": tmed(1, p),
               "kornia": tmed(2, p)})
    };
    Ok(json!({
        "images": images.len(),
        "marker_free_images": empty_images,
        "median_ms": (0..threads.len()).map(ms_json).collect::<Vec<_>>(),
        "overcam": names[0].json(),
        "overcam_subpix": names[1].json(),
        "kornia": names[2].json(),
        "kornia_raw_coordinates": names[3].json(),
        "opencv_none": if cv_by_file.is_empty() { Value::Null } else { cv_scores[0].json() },
        "opencv_subpix": if cv_by_file.is_empty() { Value::Null } else { cv_scores[1].json() },
        "kornia_corner_maps": maps.iter().map(|(m, n)| json!({"map": m.label(), "count": n})).collect::<Vec<_>>(),
        "kornia_offset_px": [offset.x, offset.y],
    }))
}

/// One synthetic marker: corners (pixels) and the true pose (object → camera).
struct PoseCase {
    corners: Vec<Vector2<f64>>,
    rotation: Matrix3<f64>,
    tvec: Vector3<f64>,
}

/// The 1000 markers of `bench_pose` (`overcam_tools::pose_markers`), with
/// their true poses.
fn pose_cases(model: &CameraModel) -> Vec<PoseCase> {
    pose_markers::markers(model)
        .into_iter()
        .map(|m| PoseCase {
            corners: m.corners,
            rotation: *Rotation3::new(m.rvec).matrix(),
            tvec: m.tvec,
        })
        .collect()
}

/// A pose method: corners (pixels) → rotation and translation (object → camera), if any.
type PoseFn<'a> = Box<dyn Fn(&[Vector2<f64>]) -> Option<(Matrix3<f64>, Vector3<f64>)> + 'a>;

fn mat_from_cols_f32(c: [f32; 9]) -> Matrix3<f64> {
    Matrix3::from_column_slice(&c.map(f64::from))
}

/// Normalised coordinates of the corners through overcam's accurate undistortion.
fn normalised(model: &CameraModel, c: &[Vector2<f64>]) -> Option<Vec<Vector2<f64>>> {
    let u = undistort_points(model, c, UndistortMode::accurate()).ok()?;
    Some(u.iter().map(|p| p.normalized).collect())
}

/// The pose part: µs per pose and error against the truth, corner noise 0 and 0.5 px.
fn poses(seconds: f64, md: &mut String) -> Result<Value> {
    let model = pose_markers::camera();
    let cases = pose_cases(&model);
    let obj = marker_object_points(POSE_SIDE_M)?;
    let crit = RefineCriteria::default();
    let obj_f32: Vec<Vec3AF32> = obj
        .iter()
        .map(|p| Vec3AF32::new(p.x as f32, p.y as f32, p.z as f32))
        .collect();
    let obj_f64: [Vec3F64; 4] = obj.map(|p| Vec3F64::new(p.x, p.y, p.z));
    let k_id = Mat3AF32::IDENTITY;
    let epnp = EPnPParams::default();
    let epnp_lm = EPnPParams {
        refine_lm: Some(LMRefineParams::default()),
        ..EPnPParams::default()
    };
    let pinhole = kornia_3d::camera::PinholeCamera::IDENTITY;
    let m = &model;
    let kornia_epnp = |params: &EPnPParams, c: &[Vector2<f64>]| {
        let n = normalised(m, c)?;
        let img: Vec<Vec2F32> = n
            .iter()
            .map(|p| Vec2F32::new(p.x as f32, p.y as f32))
            .collect();
        let r = solve_epnp(&obj_f32, &img, &k_id, None, params).ok()?;
        Some((
            mat_from_cols_f32(r.rotation.to_cols_array()),
            Vector3::new(
                f64::from(r.translation.x),
                f64::from(r.translation.y),
                f64::from(r.translation.z),
            ),
        ))
    };
    let methods: Vec<(&str, PoseFn)> = vec![
        (
            "overcam solve_square (accurate)",
            Box::new(|c: &[Vector2<f64>]| {
                let p = solve_square(m, POSE_SIDE_M, c, UndistortMode::accurate()).ok()?;
                Some((*Rotation3::new(p.best.rvec).matrix(), p.best.tvec))
            }),
        ),
        (
            "overcam solve_square (accurate) + refine_pair",
            Box::new(|c: &[Vector2<f64>]| {
                let p = solve_square(m, POSE_SIDE_M, c, UndistortMode::accurate()).ok()?;
                let r = refine_pair(m, &obj, c, &p, &crit).ok()?;
                Some((*Rotation3::new(r.best.rvec).matrix(), r.best.tvec))
            }),
        ),
        (
            "kornia-3d EPnP (f32)",
            Box::new(|c: &[Vector2<f64>]| kornia_epnp(&epnp, c)),
        ),
        (
            "kornia-3d EPnP + LM (f32)",
            Box::new(|c: &[Vector2<f64>]| kornia_epnp(&epnp_lm, c)),
        ),
        (
            "kornia-3d estimate_planar_pose (f64, 50 it.)",
            Box::new(|c: &[Vector2<f64>]| {
                let n = normalised(m, c)?;
                let img: [Vec2F64; 4] = std::array::from_fn(|i| Vec2F64::new(n[i].x, n[i].y));
                let r = estimate_planar_pose(&obj_f64, &img, &pinhole, PLANAR_ITERS).ok()?;
                let (rot, t) = r.best.pose.to_rt();
                Some((
                    Matrix3::from_column_slice(&rot.to_cols_array()),
                    Vector3::new(t.x, t.y, t.z),
                ))
            }),
        ),
        (
            "(overcam accurate undistortion of the 4 corners alone)",
            Box::new(|c: &[Vector2<f64>]| {
                black_box(normalised(m, c));
                None
            }),
        ),
    ];
    let noises = [0.0, 0.5];
    let mut rng = SimRng::new(0x00b3_7c4e);
    let noisy: Vec<Vec<Vec<Vector2<f64>>>> = noises
        .iter()
        .map(|&s| {
            cases
                .iter()
                .map(|c| {
                    c.corners
                        .iter()
                        .map(|p| {
                            let (a, b) = rng.gaussian_pair();
                            p + Vector2::new(a, b) * s
                        })
                        .collect()
                })
                .collect()
        })
        .collect();
    let _ = writeln!(
        md,
        "### Pose: {} synthetic 10 cm markers (`bench_pose` generator: 0.5-2.5 m, tilt ≤ 50°, \
         1080p, k1 = −0.30)\n",
        cases.len()
    );
    let _ = writeln!(
        md,
        "kornia gets the corners undistorted to normalised coordinates by overcam's accurate \
         mode (identity K), and its times include that undistortion (last row), as \
         `solve_square`'s do. Errors: rotation angle of R_est·R_trueᵀ (degrees), |t_est − t_true| \
         (mm), median / 95th percentile; Gaussian corner noise σ per coordinate; 1 thread.\n"
    );
    let _ = writeln!(
        md,
        "| method | µs/pose σ=0 | µs/pose σ=0.5 | rot. err σ=0 | trans. err σ=0 mm | rot. err σ=0.5 | trans. err σ=0.5 mm | failures σ=0 / 0.5 |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|---|---|");
    let mut out = Vec::new();
    for (name, f) in &methods {
        let mut per_noise = Vec::new();
        let mut cells_t = Vec::new();
        let mut cells_e = Vec::new();
        let mut fails = Vec::new();
        for (ni, sets) in noisy.iter().enumerate() {
            let start = Instant::now();
            let mut n = 0u64;
            while start.elapsed().as_secs_f64() < seconds {
                for s in sets {
                    black_box(f(black_box(s)));
                }
                n += sets.len() as u64;
            }
            let us = start.elapsed().as_secs_f64() * 1e6 / n as f64;
            let mut rot = Vec::new();
            let mut tra = Vec::new();
            let mut failed = 0;
            for (s, c) in sets.iter().zip(&cases) {
                match f(s) {
                    Some((r, t)) if r.iter().chain(t.iter()).all(|v| v.is_finite()) => {
                        let d = r * c.rotation.transpose();
                        let cos = ((d.trace() - 1.0) / 2.0).clamp(-1.0, 1.0);
                        rot.push(cos.acos().to_degrees());
                        tra.push((t - c.tvec).norm() * 1e3);
                    }
                    _ => failed += 1,
                }
            }
            let undistort_only = name.starts_with('(');
            let stats = |v: &mut Vec<f64>| (median(v), quantile(v, 0.95));
            let (rm, r95) = stats(&mut rot);
            let (tm, t95) = stats(&mut tra);
            cells_t.push(format!("{us:.2}"));
            if undistort_only {
                cells_e.push("-".to_string());
                cells_e.push("-".to_string());
            } else {
                cells_e.push(format!("{rm:.3} / {r95:.3}°"));
                cells_e.push(format!("{tm:.2} / {t95:.2}"));
                fails.push(failed.to_string());
            }
            per_noise.push(json!({
                "noise_px": noises[ni], "us_per_pose": us,
                "rotation_err_deg_median": if undistort_only { Value::Null } else { json!(rm) },
                "rotation_err_deg_p95": if undistort_only { Value::Null } else { json!(r95) },
                "translation_err_mm_median": if undistort_only { Value::Null } else { json!(tm) },
                "translation_err_mm_p95": if undistort_only { Value::Null } else { json!(t95) },
                "failures": if undistort_only { Value::Null } else { json!(failed) },
            }));
        }
        let _ = writeln!(
            md,
            "| {name} | {} | {} | {} | {} | {} | {} | {} |",
            cells_t[0],
            cells_t[1],
            cells_e[0],
            cells_e[1],
            cells_e[2],
            cells_e[3],
            if fails.is_empty() {
                "-".to_string()
            } else {
                fails.join(" / ")
            }
        );
        out.push(json!({"method": name, "results": per_noise}));
    }
    Ok(json!({"markers": cases.len(), "side_m": POSE_SIDE_M, "methods": out}))
}

fn main() -> Result<()> {
    // The workspace root (this crate is crates/overcam-peers).
    let root = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../.."));
    let mut data: Option<PathBuf> = None;
    let mut json_path: Option<PathBuf> = None;
    let mut renders_dir = root.join("target/renders");
    let mut opencv = root.join("target/opencv");
    let mut runs = 5usize;
    let mut seconds = 0.5f64;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let mut value = || args.next().with_context(|| format!("{a} needs a value"));
        match a.as_str() {
            "--data" => data = Some(value()?.into()),
            "--json" => json_path = Some(value()?.into()),
            "--renders" => renders_dir = value()?.into(),
            "--opencv" => opencv = value()?.into(),
            "--runs" => runs = value()?.parse().context("--runs: a positive integer")?,
            "--seconds" => seconds = value()?.parse().context("--seconds: a number")?,
            other => bail!(
                "unknown argument {other:?} (usage: --data DIR --json FILE [--renders DIR] \
                 [--opencv DIR] [--runs N] [--seconds S])"
            ),
        }
    }
    let data = data.context("--data DIR (the shared photo sets) is required")?;
    let json_path = json_path.context("--json FILE is required")?;
    if runs == 0 {
        bail!("--runs must be at least 1");
    }
    let pools = vec![
        rayon::ThreadPoolBuilder::new().num_threads(1).build()?,
        rayon::ThreadPoolBuilder::new().build()?,
    ];
    let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    let load = load.split_whitespace().next().unwrap_or("?").to_string();
    let mut md = String::new();
    let _ = writeln!(md, "## Peers: kornia-apriltag and kornia-3d\n");
    let _ = writeln!(
        md,
        "kornia-apriltag 0.2.0 and kornia-3d 0.2.0 (default features, pure Rust, dev-dependencies \
         of overcam only), release build, rayon default pool = {} threads, load average {load} \
         at the start: wall-clock numbers on a shared machine are indicative. overcam's \
         `Detector` uses dictionary apriltag_36h11 with OpenCV's default parameters (refine \
         none) and with subpix; kornia-apriltag uses `DecodeTagsConfig::new([Tag36H11])` \
         (its defaults: decimation 2, edge refinement on). Corner conventions: kornia's `quad.corners` are in quad-fitting order (not the tag's), so \
         its corners are taken as the tag-frame corners (−1,−1), (1,−1), (1,1), (−1,1) projected \
         through its decoded homography, mapped to OpenCV's TL, TR, BR, BL by \
         `opencv[i] = tag[(i + 2) % 4]`, and its +0.5 pixel-centre convention shifted by −{KORNIA_OFFSET_PX} px.\n",
        pools[1].current_num_threads()
    );
    let photos_json = photos(&data, &opencv, runs, &pools, &mut md)?;
    let renders_json = renders(&renders_dir, &opencv, runs, &pools, &mut md)?;
    let pose_json = poses(seconds, &mut md)?;
    print!("{md}");
    let out = json!({
        "kornia_apriltag": "0.2.0",
        "kornia_3d": "0.2.0",
        "threads_default_pool": pools[1].current_num_threads(),
        "load_average_start": load,
        "runs": runs,
        "photos": photos_json,
        "renders": renders_json,
        "pose": pose_json,
    });
    std::fs::write(&json_path, serde_json::to_string_pretty(&out)?)
        .with_context(|| format!("writing {}", json_path.display()))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use overcam::camera::{Distortion, ImageSize, Intrinsics};
    use overcam_sim::{Background, PlacedMarker, Renderer, Scene, View};

    fn square() -> Quad {
        [
            Point2::new(10.0, 10.0),
            Point2::new(50.0, 12.0),
            Point2::new(48.0, 52.0),
            Point2::new(8.0, 50.0),
        ]
    }

    #[test]
    fn best_map_undoes_a_shift_and_a_winding() {
        let q = square();
        for m in CornerMap::all() {
            // A detector reporting detected[m.index(i)] = q[i] needs the inverse permutation.
            let mut detected = [Point2::origin(); 4];
            for i in 0..4 {
                detected[m.index(i)] = q[i];
            }
            let (found, dist) = best_map(&detected, &q);
            assert_eq!(found.apply(&detected), q, "map {m:?} -> found {found:?}");
            assert!(dist < 1e-12);
        }
    }

    /// One rendered apriltag_36h11 marker, rolled and tilted: kornia's corners mapped with
    /// [`kornia_to_opencv`] land on the true corners in OpenCV's order.
    #[test]
    fn kornia_corners_map_onto_opencv_order_on_a_rendered_marker() {
        let model = CameraModel::new(
            Intrinsics::new(560.0, 560.0, 319.5, 239.5, 0.0).expect("intrinsics"),
            Distortion::none(),
        )
        .expect("camera");
        let renderer =
            Renderer::new(model, ImageSize::new(640, 480).expect("size"), 2).expect("renderer");
        let dict = Dictionary::predefined("apriltag_36h11").expect("dictionary");
        let view = View::facing(560.0 * 0.1 / 160.0, Point2::new(300.0, 250.0))
            .tilted(25.0, 40.0)
            .rolled(33.0);
        let pose = view.pose(renderer.camera()).expect("pose");
        let marker = PlacedMarker::new(dict, 7, 0.1, pose).expect("marker");
        let scene = Scene::new(Background::uniform(0.8), vec![marker]);
        let rendered = renderer.render(&scene).expect("render");
        let truth = rendered.truth[0].corners.expect("corners");
        let mut dets = Detectors::new().expect("detectors");
        let found = dets
            .kornia(&to_kornia(&rendered.image).expect("image"))
            .expect("kornia");
        assert_eq!(found.len(), 1, "kornia found {found:?}");
        assert_eq!(found[0].id, 7);
        let mapped = kornia_to_opencv(&found[0].corners);
        for i in 0..4 {
            let e = (mapped[i] - truth[i]).norm();
            assert!(
                e < 0.5,
                "corner {i}: kornia mapped {:?}, truth {:?}",
                mapped[i],
                truth[i]
            );
        }
    }
}
