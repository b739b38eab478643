//! A small Levenberg–Marquardt driver on the normal equations, generic over how a problem
//! builds and solves them.
//!
//! The loop is OpenCV's `CvLevMarq` (the one `calibrateCamera` uses): λ starts at 10⁻³, a
//! step solves (JᵀJ with its diagonal multiplied by 1 + λ)·δ = Jᵀe and tries p − δ; a step
//! that lowers Σe² is accepted and divides λ by 10, one that does not multiplies λ by 10
//! and is retried (up to λ = 10¹⁶). Unlike OpenCV's fixed 30 iterations it also stops on
//! convergence: a relative step below `step_tolerance` or a relative decrease of Σe² below
//! `cost_tolerance`.
//!
//! A problem implements [`NormalEquations`]: it linearises at a point (keeping JᵀJ and Jᵀe
//! in whatever block structure suits it), evaluates the cost, and solves the damped system.
//! [`DenseProblem`] + [`DenseNormal`] cover small dense problems (a homography, a pose);
//! the calibration builds its own blocks and solves with a Schur complement.

use nalgebra::{DMatrix, DVector};

/// A least-squares problem seen through its normal equations.
pub trait NormalEquations {
    /// Number of parameters.
    fn len(&self) -> usize;

    /// True when there are no parameters.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Σe² at `params`, `None` when the model cannot be evaluated there (a point behind the
    /// camera, a non-finite value): the step is then rejected like a worse one.
    fn cost(&mut self, params: &[f64]) -> Option<f64>;

    /// Linearises at `params` (keeping JᵀJ and Jᵀe) and returns Σe² there.
    fn linearize(&mut self, params: &[f64]) -> Option<f64>;

    /// Solves (JᵀJ with its diagonal × (1 + λ))·δ = Jᵀe for the last linearisation, writing
    /// δ (the step is p − δ). False when the system is singular.
    fn solve_damped(&mut self, lambda: f64, delta: &mut [f64]) -> bool;
}

/// When to stop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LmSettings {
    /// Accepted iterations at most (OpenCV's calibration: 30).
    pub max_iterations: usize,
    /// Stop when ‖δ‖ / max(‖p‖, tiny) falls below this.
    pub step_tolerance: f64,
    /// Stop when an accepted step lowers Σe² by less than this fraction.
    pub cost_tolerance: f64,
}

impl Default for LmSettings {
    fn default() -> Self {
        Self {
            max_iterations: 100,
            step_tolerance: 1e-13,
            cost_tolerance: 1e-13,
        }
    }
}

/// What the driver did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LmReport {
    /// Accepted iterations.
    pub iterations: usize,
    /// Σe² at the start.
    pub initial_cost: f64,
    /// Σe² at the returned parameters.
    pub final_cost: f64,
    /// True when a tolerance stopped the loop (not the iteration limit nor λ's ceiling).
    pub converged: bool,
}

/// log₁₀ of λ's bounds (OpenCV: ±16).
const LAMBDA_LOG10_MAX: i32 = 16;
const LAMBDA_LOG10_MIN: i32 = -16;
/// OpenCV's starting λ = 10⁻³.
const LAMBDA_LOG10_START: i32 = -3;

/// Minimises Σe² from `params` (updated in place). Returns `None` when the start cannot be
/// evaluated.
pub fn minimize<P: NormalEquations + ?Sized>(
    problem: &mut P,
    params: &mut [f64],
    settings: &LmSettings,
) -> Option<LmReport> {
    let n = problem.len();
    let mut cost = problem.linearize(params)?;
    if !cost.is_finite() {
        return None;
    }
    let initial_cost = cost;
    let mut lambda_lg10 = LAMBDA_LOG10_START;
    let mut delta = vec![0.0; n];
    let mut trial = vec![0.0; n];
    let mut iterations = 0;
    let mut converged = false;
    'outer: while iterations < settings.max_iterations {
        if cost == 0.0 {
            converged = true;
            break;
        }
        // Try steps with growing λ until one lowers the cost.
        loop {
            let lambda = 10f64.powi(lambda_lg10);
            let solved = problem.solve_damped(lambda, &mut delta);
            let mut new_cost = None;
            if solved && delta.iter().all(|d| d.is_finite()) {
                for ((t, p), d) in trial.iter_mut().zip(params.iter()).zip(&delta) {
                    *t = p - d;
                }
                new_cost = problem.cost(&trial).filter(|c| c.is_finite());
            }
            match new_cost {
                Some(c) if c <= cost => {
                    let step = norm(&delta);
                    let scale = norm(params).max(f64::MIN_POSITIVE);
                    params.copy_from_slice(&trial);
                    iterations += 1;
                    lambda_lg10 = (lambda_lg10 - 1).max(LAMBDA_LOG10_MIN);
                    let decrease = (cost - c) / cost.max(f64::MIN_POSITIVE);
                    cost = match problem.linearize(params) {
                        Some(c) => c,
                        None => break 'outer,
                    };
                    if step / scale < settings.step_tolerance || decrease < settings.cost_tolerance
                    {
                        converged = true;
                        break 'outer;
                    }
                    break;
                }
                _ => {
                    lambda_lg10 += 1;
                    if lambda_lg10 > LAMBDA_LOG10_MAX {
                        // No step lowers the cost: a (numerical) minimum.
                        converged = true;
                        break 'outer;
                    }
                }
            }
        }
    }
    Some(LmReport {
        iterations,
        initial_cost,
        final_cost: cost,
        converged,
    })
}

fn norm(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

/// A small problem given by its residuals and dense Jacobian.
pub trait DenseProblem {
    /// Number of parameters.
    fn params(&self) -> usize;
    /// Number of residuals.
    fn residuals(&self) -> usize;
    /// Writes the residuals at `p` and, when asked, the Jacobian (residuals × params).
    /// False when the model cannot be evaluated at `p`.
    fn evaluate(&self, p: &[f64], e: &mut DVector<f64>, jac: Option<&mut DMatrix<f64>>) -> bool;
}

/// [`NormalEquations`] for a [`DenseProblem`]: forms JᵀJ and Jᵀe, solves by Cholesky
/// (SVD when Cholesky fails).
#[derive(Debug, Clone)]
pub struct DenseNormal<P> {
    /// The problem.
    pub problem: P,
    jtj: DMatrix<f64>,
    jte: DVector<f64>,
    e: DVector<f64>,
    jac: DMatrix<f64>,
}

impl<P: DenseProblem> DenseNormal<P> {
    /// Wraps a problem.
    pub fn new(problem: P) -> Self {
        let (n, m) = (problem.params(), problem.residuals());
        Self {
            problem,
            jtj: DMatrix::zeros(n, n),
            jte: DVector::zeros(n),
            e: DVector::zeros(m),
            jac: DMatrix::zeros(m, n),
        }
    }
}

impl<P: DenseProblem> NormalEquations for DenseNormal<P> {
    fn len(&self) -> usize {
        self.problem.params()
    }

    fn cost(&mut self, params: &[f64]) -> Option<f64> {
        self.problem
            .evaluate(params, &mut self.e, None)
            .then(|| self.e.norm_squared())
    }

    fn linearize(&mut self, params: &[f64]) -> Option<f64> {
        if !self
            .problem
            .evaluate(params, &mut self.e, Some(&mut self.jac))
        {
            return None;
        }
        self.jtj = self.jac.tr_mul(&self.jac);
        self.jte = self.jac.tr_mul(&self.e);
        Some(self.e.norm_squared())
    }

    fn solve_damped(&mut self, lambda: f64, delta: &mut [f64]) -> bool {
        match solve_marquardt(&self.jtj, &self.jte, lambda) {
            Some(d) => {
                delta.copy_from_slice(d.as_slice());
                true
            }
            None => false,
        }
    }
}

/// Solves (A with its diagonal × (1 + λ))·x = b, A symmetric positive semi-definite:
/// Cholesky, then SVD (pseudo-inverse) when Cholesky fails. `None` when no finite solution.
pub fn solve_marquardt(a: &DMatrix<f64>, b: &DVector<f64>, lambda: f64) -> Option<DVector<f64>> {
    let mut m = a.clone();
    for i in 0..m.nrows() {
        m[(i, i)] *= 1.0 + lambda;
    }
    solve_spd(m, b)
}

/// Solves the symmetric positive semi-definite system m·x = b (Cholesky, SVD fallback).
pub fn solve_spd(m: DMatrix<f64>, b: &DVector<f64>) -> Option<DVector<f64>> {
    if let Some(ch) = m.clone().cholesky() {
        let x = ch.solve(b);
        if x.iter().all(|v| v.is_finite()) {
            return Some(x);
        }
    }
    let svd = m.svd(true, true);
    let tol = svd.singular_values.max() * 1e-15 * b.len().max(1) as f64;
    let x = svd.solve(b, tol).ok()?;
    x.iter().all(|v| v.is_finite()).then_some(x)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Rosenbrock as least squares: e = (10(y − x²), 1 − x).
    struct Rosenbrock;

    impl DenseProblem for Rosenbrock {
        fn params(&self) -> usize {
            2
        }
        fn residuals(&self) -> usize {
            2
        }
        fn evaluate(
            &self,
            p: &[f64],
            e: &mut DVector<f64>,
            jac: Option<&mut DMatrix<f64>>,
        ) -> bool {
            e[0] = 10.0 * (p[1] - p[0] * p[0]);
            e[1] = 1.0 - p[0];
            if let Some(j) = jac {
                j[(0, 0)] = -20.0 * p[0];
                j[(0, 1)] = 10.0;
                j[(1, 0)] = -1.0;
                j[(1, 1)] = 0.0;
            }
            true
        }
    }

    #[test]
    fn minimizes_rosenbrock_to_its_root() {
        let mut problem = DenseNormal::new(Rosenbrock);
        let mut p = [-1.2, 1.0];
        let report = minimize(&mut problem, &mut p, &LmSettings::default()).unwrap();
        assert!(
            (p[0] - 1.0).abs() < 1e-9 && (p[1] - 1.0).abs() < 1e-9,
            "{p:?}"
        );
        assert!(report.final_cost < 1e-18 && report.converged, "{report:?}");
    }

    /// Fitting y = a·exp(b·t) where the model overflows for large b: the step is rejected.
    struct Exponential(Vec<(f64, f64)>);

    impl DenseProblem for Exponential {
        fn params(&self) -> usize {
            2
        }
        fn residuals(&self) -> usize {
            self.0.len()
        }
        fn evaluate(
            &self,
            p: &[f64],
            e: &mut DVector<f64>,
            jac: Option<&mut DMatrix<f64>>,
        ) -> bool {
            let mut jac = jac;
            for (i, &(t, y)) in self.0.iter().enumerate() {
                let ex = (p[1] * t).exp();
                if !ex.is_finite() {
                    return false;
                }
                e[i] = p[0] * ex - y;
                if let Some(j) = jac.as_deref_mut() {
                    j[(i, 0)] = ex;
                    j[(i, 1)] = p[0] * t * ex;
                }
            }
            true
        }
    }

    #[test]
    fn fits_an_exponential_exactly() {
        let data: Vec<(f64, f64)> = (0..10)
            .map(|i| {
                let t = f64::from(i) * 0.3;
                (t, 2.0 * (0.7 * t).exp())
            })
            .collect();
        let mut problem = DenseNormal::new(Exponential(data));
        let mut p = [1.0, 0.0];
        minimize(&mut problem, &mut p, &LmSettings::default()).unwrap();
        assert!(
            (p[0] - 2.0).abs() < 1e-9 && (p[1] - 0.7).abs() < 1e-9,
            "{p:?}"
        );
    }

    #[test]
    fn unevaluable_start_is_none() {
        let mut problem = DenseNormal::new(Exponential(vec![(1000.0, 1.0)]));
        let mut p = [1.0, 1.0];
        assert!(minimize(&mut problem, &mut p, &LmSettings::default()).is_none());
    }
}
