//! Choosing the lens model by held-out reprojection error (`overcam calibrate --model auto`).
//!
//! The training RMS always favours the model with more parameters, so each candidate is
//! scored on views it was not fitted to: the views are split into `folds` groups (view i in
//! group i mod folds); for each group the candidate is calibrated on the other views, and each
//! held-out view's pose is then estimated with those intrinsics fixed (IPPE, then LM, as
//! [`check_calibration`]). The held-out RMS is sqrt(Σ‖e‖² / N) over every held-out point.
//! The candidate with the lowest held-out RMS wins, except that a candidate with fewer
//! parameters within [`PARSIMONY`] of the best is preferred (a simpler lens that predicts
//! as well is the safer one to ship). A candidate that fails on some fold or cannot place a
//! held-out view loses to every candidate that does not.

use super::calibrate::{calibrate, check_calibration, CalibrationOptions, CalibrationResult, View};
use super::error::CalibError;
use crate::camera::{ImageSize, LensModel};

/// A simpler model within this fraction of the best held-out RMS is chosen instead.
pub const PARSIMONY: f64 = 0.02;
/// Fewest views for a held-out comparison: every fold must leave a calibration of at least
/// [`super::calibrate::MIN_VIEWS`] views and hold out at least one.
pub const MIN_SELECTION_VIEWS: usize = 4;

/// A lens model `calibrate --model` can fit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CalibModel {
    /// k1 k2 p1 p2 k3 (OpenCV's default).
    Standard,
    /// k1 k2 p1 p2 k3 k4 k5 k6 (`CALIB_RATIONAL_MODEL`).
    Rational,
    /// Kannala-Brandt k1..k4 (`cv::fisheye`).
    Fisheye,
}

impl CalibModel {
    /// Every model, simplest first.
    pub const ALL: [CalibModel; 3] = [
        CalibModel::Fisheye,
        CalibModel::Standard,
        CalibModel::Rational,
    ];

    /// The name used on the command line and in the JSON summary.
    pub fn name(self) -> &'static str {
        match self {
            CalibModel::Standard => "standard",
            CalibModel::Rational => "rational",
            CalibModel::Fisheye => "fisheye",
        }
    }

    /// Free intrinsic parameters with default options (fx fy cx cy + coefficients).
    pub fn parameters(self) -> usize {
        match self {
            CalibModel::Fisheye => 8,
            CalibModel::Standard => 9,
            CalibModel::Rational => 12,
        }
    }

    /// `base` with this model's lens and coefficient options.
    pub fn options(self, base: &CalibrationOptions) -> CalibrationOptions {
        let mut o = *base;
        match self {
            CalibModel::Standard => {
                o.lens = LensModel::Standard;
                o.rational = false;
            }
            CalibModel::Rational => {
                o.lens = LensModel::Standard;
                o.rational = true;
            }
            CalibModel::Fisheye => {
                o.lens = LensModel::Fisheye;
                o.rational = false;
                o.fix_k3 = false;
                o.zero_tangent = false;
            }
        }
        o
    }
}

impl std::fmt::Display for CalibModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// One candidate's scores.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelScore {
    /// The candidate.
    pub model: CalibModel,
    /// RMS of the calibration on all views, pixels (`None` when it failed).
    pub rms: Option<f64>,
    /// sqrt(Σ‖e‖² / N) over the held-out points, pixels (`None` when no fold succeeded).
    pub holdout_rms: Option<f64>,
    /// Held-out views that could not be placed, or folds that failed, with the reason.
    pub failures: Vec<String>,
}

/// The chosen model, its calibration on all views, and why.
#[derive(Debug, Clone)]
pub struct Selection {
    /// The winner.
    pub chosen: CalibModel,
    /// Its calibration on every view.
    pub result: CalibrationResult,
    /// Every candidate's scores, in the order given.
    pub scores: Vec<ModelScore>,
    /// One sentence: the comparison that decided.
    pub reason: String,
    /// Number of folds used.
    pub folds: usize,
}

/// Held-out score of one candidate.
fn score(
    model: CalibModel,
    views: &[View],
    size: ImageSize,
    options: &CalibrationOptions,
    folds: usize,
) -> (ModelScore, Result<CalibrationResult, CalibError>) {
    let mut failures = Vec::new();
    let full = calibrate(views, size, options);
    if let Err(e) = &full {
        failures.push(format!("all views: {e}"));
    }
    let (mut sum_sq, mut points) = (0.0, 0usize);
    for fold in 0..folds {
        #[allow(clippy::type_complexity)]
        let (held, train): (Vec<(usize, &View)>, Vec<(usize, &View)>) = views
            .iter()
            .enumerate()
            .partition(|(i, _)| i % folds == fold);
        let train: Vec<View> = train.into_iter().map(|(_, v)| v.clone()).collect();
        let fit = match calibrate(&train, size, options) {
            Ok(f) => f,
            Err(e) => {
                failures.push(format!("fold {fold}: {e}"));
                continue;
            }
        };
        for (i, v) in held {
            match check_calibration(&fit.model, std::slice::from_ref(v), None) {
                Ok(c) => {
                    let n = v.object_points.len();
                    sum_sq += c.rms * c.rms * n as f64;
                    points += n;
                }
                Err(e) => failures.push(format!("held-out view {i}: {e}")),
            }
        }
    }
    let holdout_rms = (points > 0).then(|| (sum_sq / points as f64).sqrt());
    (
        ModelScore {
            model,
            rms: full.as_ref().ok().map(|r| r.rms),
            holdout_rms,
            failures,
        },
        full,
    )
}

/// Fits each of `candidates` (options from `base`) and picks one by `folds`-fold held-out
/// RMS (see the module doc). `folds` is clamped to [2, views].
///
/// # Errors
/// [`CalibError::TooFewViews`] below [`MIN_SELECTION_VIEWS`]; [`CalibError::BadOption`]
/// without candidates; the last candidate's error when none calibrates.
pub fn select_model(
    views: &[View],
    size: ImageSize,
    base: &CalibrationOptions,
    candidates: &[CalibModel],
    folds: usize,
) -> Result<Selection, CalibError> {
    if views.len() < MIN_SELECTION_VIEWS {
        return Err(CalibError::TooFewViews {
            count: views.len(),
            required: MIN_SELECTION_VIEWS,
        });
    }
    if candidates.is_empty() {
        return Err(CalibError::BadOption {
            name: "candidates",
            value: 0.0,
            requirement: "at least one model",
        });
    }
    // Every training set keeps at least MIN_VIEWS views.
    let n = views.len();
    let mut folds = folds.clamp(2, n);
    while n - n.div_ceil(folds) < super::calibrate::MIN_VIEWS && folds < n {
        folds += 1;
    }
    let mut scores = Vec::new();
    let mut results = Vec::new();
    let mut last_err = None;
    for &m in candidates {
        let (s, r) = score(m, views, size, &m.options(base), folds);
        scores.push(s);
        results.push(match r {
            Ok(r) => Some(r),
            Err(e) => {
                last_err = Some(e);
                None
            }
        });
    }
    // Rank: complete candidates (a full calibration, no failures) before the rest, then by
    // held-out RMS.
    let key = |s: &ModelScore, r: &Option<CalibrationResult>| {
        (
            r.is_none() || s.holdout_rms.is_none(),
            !s.failures.is_empty(),
            s.holdout_rms.unwrap_or(f64::INFINITY),
        )
    };
    let best = (0..scores.len())
        .min_by(|&a, &b| {
            let (ka, kb) = (key(&scores[a], &results[a]), key(&scores[b], &results[b]));
            (ka.0, ka.1).cmp(&(kb.0, kb.1)).then(ka.2.total_cmp(&kb.2))
        })
        .unwrap_or(0);
    if results[best].is_none() {
        return Err(last_err.unwrap_or(CalibError::DegenerateViews {
            reason: "no candidate model calibrates".into(),
        }));
    }
    let best_key = key(&scores[best], &results[best]);
    let best_rms = best_key.2;
    // Parsimony: the simplest complete candidate within PARSIMONY of the best.
    let chosen = (0..scores.len())
        .filter(|&i| {
            let k = key(&scores[i], &results[i]);
            (k.0, k.1) == (best_key.0, best_key.1) && k.2 <= best_rms * (1.0 + PARSIMONY)
        })
        .min_by_key(|&i| scores[i].model.parameters())
        .unwrap_or(best);
    let describe = |s: &ModelScore| match s.holdout_rms {
        Some(h) if s.failures.is_empty() => format!("{} {h:.3} px", s.model),
        Some(h) => format!("{} {h:.3} px with {} failures", s.model, s.failures.len()),
        None => format!("{} failed", s.model),
    };
    let others: Vec<String> = scores
        .iter()
        .enumerate()
        .filter(|&(i, _)| i != chosen)
        .map(|(_, s)| describe(s))
        .collect();
    let mut reason = format!(
        "{}: held-out RMS {} ({}-fold over {} views){}",
        scores[chosen].model,
        describe(&scores[chosen])
            .split_once(' ')
            .map_or(String::new(), |(_, r)| r.to_string()),
        folds,
        views.len(),
        if others.is_empty() {
            String::new()
        } else {
            format!(", against {}", others.join(", "))
        }
    );
    if chosen != best {
        reason.push_str(&format!(
            "; {} has fewer parameters and is within {:.0} % of the best ({})",
            scores[chosen].model,
            PARSIMONY * 100.0,
            scores[best].model
        ));
    }
    let result = results[chosen]
        .take()
        .ok_or_else(|| CalibError::DegenerateViews {
            reason: "the chosen model has no calibration".into(),
        })?;
    Ok(Selection {
        chosen: scores[chosen].model,
        result,
        scores,
        reason,
        folds,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::calib::calibrate::{spread_views, Spread};
    use crate::camera::{CameraModel, Distortion, Intrinsics};

    fn views(model: &CameraModel, size: ImageSize, n: usize, seed: u64) -> Vec<View> {
        let spread = Spread {
            depth_m: (0.3, 0.6),
            rotation_rad: [0.6, 0.6, 0.4],
            x_per_depth: (-1.2, 0.9),
            y_per_depth: (-1.1, 0.9),
        };
        spread_views(model, size, n, 0.1, seed, &spread)
    }

    /// A fisheye lens is recognised as one: the pinhole models cannot follow it out to the
    /// edge of the field and predict held-out views worse.
    #[test]
    fn a_fisheye_lens_selects_the_fisheye_model() {
        let size = ImageSize::new(848, 800).unwrap();
        let truth = CameraModel::new(
            Intrinsics::new(286.0, 286.5, 421.0, 403.0, 0.0).unwrap(),
            Distortion::fisheye([-0.004, 0.038, -0.036, 0.006]).unwrap(),
        )
        .unwrap();
        let vs = views(&truth, size, 12, 3);
        let s = select_model(
            &vs,
            size,
            &CalibrationOptions::default(),
            &CalibModel::ALL,
            4,
        )
        .unwrap();
        assert_eq!(s.chosen, CalibModel::Fisheye, "{}", s.reason);
        assert!(
            s.reason.starts_with("fisheye: held-out RMS"),
            "{}",
            s.reason
        );
        assert!(s.result.model.distortion.is_fisheye());
        assert_eq!(s.scores.len(), 3);
    }

    /// A mild lens (the standard model's own) picks the standard model, not the rational
    /// one with its extra parameters.
    #[test]
    fn a_mild_lens_selects_the_standard_model() {
        let size = ImageSize::new(1280, 720).unwrap();
        let truth = CameraModel::new(
            Intrinsics::new(900.0, 905.0, 641.0, 362.0, 0.0).unwrap(),
            Distortion::from_coeffs(&[-0.28, 0.09, 0.001, -0.0005, -0.012]).unwrap(),
        )
        .unwrap();
        let vs = views(&truth, size, 12, 4);
        let s = select_model(
            &vs,
            size,
            &CalibrationOptions::default(),
            &CalibModel::ALL,
            4,
        )
        .unwrap();
        assert_eq!(s.chosen, CalibModel::Standard, "{}", s.reason);
    }

    #[test]
    fn too_few_views_is_an_error() {
        let err = select_model(
            &[],
            ImageSize::new(10, 10).unwrap(),
            &CalibrationOptions::default(),
            &CalibModel::ALL,
            4,
        )
        .unwrap_err();
        assert!(matches!(err, CalibError::TooFewViews { .. }), "{err}");
    }
}
