//! Minimising a smooth function over a box by projected BFGS.
//!
//! The method is Bertsekas' projected quasi-Newton method ("Projected Newton
//! methods for optimization problems with simple constraints", SIAM J.
//! Control Optim. 20, 1982) with the reduced BFGS update of Kelley
//! ("Iterative Methods for Optimization", SIAM 1999, §5.5.3):
//!
//! 1. The ε-active set `A` holds the variables within ε of a bound whose
//!    gradient pushes them against it, with ε = min(ε₀, ‖x − P(x − ∇f)‖∞).
//!    The rest are free (`F`).
//! 2. The direction is `d_F = −H_FF ∇f_F` (H the BFGS inverse-Hessian
//!    approximation) and `d_A = −∇f_A`; if `d_F` is not a descent
//!    direction H is reset to the identity.
//! 3. A backtracking search along the projection arc `x(α) = P(x + α d)`
//!    accepts the first α with the Armijo condition
//!    `f(x(α)) ≤ f(x) + c₁ ∇f·(x(α) − x)`.
//! 4. H is updated with the free parts of `s = x⁺ − x`, `y = ∇f⁺ − ∇f`,
//!    skipped when `yᵀs ≤ 10⁻¹⁰ ‖s‖ ‖y‖` (no curvature to learn from).
//!
//! It stops when the projected gradient's infinity norm is at most `gtol`,
//! when the relative decrease `(f − f⁺)/max(|f|, |f⁺|, 1)` is at most
//! `ftol` (or a full step predicts a decrease below f's rounding error,
//! 10⁻¹⁵ relative), or at the iteration limit.

use faer::Mat;

/// Relative size of f's rounding error that a predicted decrease must exceed.
const ROUNDING: f64 = 1e-15;

/// Why the box solver stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BoxStatus {
    /// `‖x − P(x − ∇f)‖∞ ≤ gtol`.
    ProjectedGradient,
    /// The relative decrease of f fell to `ftol` or below.
    RelativeChange,
    /// `max_iterations` reached.
    IterationLimit,
    /// No step along the projection arc decreased f enough.
    LineSearchFailed,
    /// f or its gradient was NaN or infinite where the search could not avoid it.
    NumericalError,
}

impl BoxStatus {
    /// True for the two convergence tests.
    pub fn converged(self) -> bool {
        matches!(self, BoxStatus::ProjectedGradient | BoxStatus::RelativeChange)
    }
}

/// Options of [`minimize_box`].
#[derive(Clone, Copy, Debug)]
pub struct BoxOptions {
    /// Iteration limit.
    pub max_iterations: usize,
    /// Tolerance on `‖x − P(x − ∇f)‖∞`.
    pub gtol: f64,
    /// Tolerance on the relative decrease of f (0 disables the test).
    pub ftol: f64,
    /// Most trial points per line search.
    pub max_line_search: usize,
}

impl Default for BoxOptions {
    fn default() -> Self {
        Self { max_iterations: 1000, gtol: 1e-8, ftol: 1e-15, max_line_search: 40 }
    }
}

/// What [`minimize_box`] found.
#[derive(Clone, Debug)]
pub struct BoxResult {
    /// The last iterate (within the bounds).
    pub x: Vec<f64>,
    /// f at `x`.
    pub f: f64,
    /// ∇f at `x`.
    pub grad: Vec<f64>,
    /// `‖x − P(x − ∇f)‖∞` at `x`.
    pub projected_gradient: f64,
    /// Iterations taken.
    pub iterations: usize,
    /// Calls of f.
    pub evaluations: usize,
    /// Why it stopped.
    pub status: BoxStatus,
}

/// `‖x − P(x − g)‖∞`: zero exactly at a first-order point of the box problem.
pub fn projected_gradient_norm(x: &[f64], g: &[f64], lower: &[f64], upper: &[f64]) -> f64 {
    x.iter()
        .zip(g)
        .zip(lower.iter().zip(upper))
        .map(|((&x, &g), (&l, &u))| (x - (x - g).clamp(l, u)).abs())
        .fold(0.0, f64::max)
}

fn finite(f: f64, g: &[f64]) -> bool {
    f.is_finite() && g.iter().all(|v| v.is_finite())
}

/// Minimises `f` over `lower ≤ x ≤ upper` from `x0` (projected into the box).
/// `f(x, grad)` returns the value and writes the gradient. Bounds must be
/// checked by the caller (`lower ≤ upper`, no NaN).
pub fn minimize_box(
    mut f: impl FnMut(&[f64], &mut [f64]) -> f64,
    x0: &[f64],
    lower: &[f64],
    upper: &[f64],
    opts: &BoxOptions,
) -> BoxResult {
    let n = x0.len();
    let project =
        |v: &mut [f64]| v.iter_mut().zip(lower.iter().zip(upper)).for_each(|(x, (&l, &u))| *x = x.clamp(l, u));
    let mut x = x0.to_vec();
    project(&mut x);
    let mut g = vec![0.0; n];
    let mut fx = f(&x, &mut g);
    let mut evaluations = 1;
    let result = |x: Vec<f64>, f: f64, grad: Vec<f64>, iterations, evaluations, status| {
        let projected_gradient = projected_gradient_norm(&x, &grad, lower, upper);
        BoxResult { x, f, grad, projected_gradient, iterations, evaluations, status }
    };
    if !finite(fx, &g) {
        return result(x, fx, g, 0, evaluations, BoxStatus::NumericalError);
    }
    let mut h = Mat::<f64>::identity(n, n);
    let mut h_is_identity = true;
    let mut scaled = false;
    let (mut d, mut x_new, mut g_new) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    let mut free = vec![false; n];

    for it in 0..opts.max_iterations {
        let pg = projected_gradient_norm(&x, &g, lower, upper);
        if pg <= opts.gtol {
            return result(x, fx, g, it, evaluations, BoxStatus::ProjectedGradient);
        }
        // ε-active set.
        let eps = pg.min(1e-3);
        for i in 0..n {
            let at_lower = x[i] - lower[i] <= eps && g[i] > 0.0;
            let at_upper = upper[i] - x[i] <= eps && g[i] < 0.0;
            free[i] = !(at_lower || at_upper);
        }
        let mut accepted = false;
        // Whether any trial point had a finite value: if none did, the
        // failure is numerical, not a failure to decrease.
        let mut saw_finite = false;
        for attempt in 0..2 {
            if attempt == 1 {
                if h_is_identity {
                    break;
                }
                h = Mat::identity(n, n);
                h_is_identity = true;
                scaled = false;
            }
            direction(&h, &g, &free, &mut d);
            let slope: f64 = (0..n).filter(|&i| free[i]).map(|i| g[i] * d[i]).sum();
            if slope >= 0.0 && !h_is_identity {
                // Not a descent direction on the free variables: restart from steepest descent.
                h = Mat::identity(n, n);
                h_is_identity = true;
                scaled = false;
                direction(&h, &g, &free, &mut d);
            }
            // The first steepest-descent step is scaled to move at most 1 in any variable.
            let dmax = d.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            let mut alpha = if h_is_identity && !scaled && dmax > 1.0 { 1.0 / dmax } else { 1.0 };
            for _ in 0..opts.max_line_search {
                for i in 0..n {
                    x_new[i] = x[i] + alpha * d[i];
                }
                project(&mut x_new);
                let decrease: f64 = (0..n).map(|i| g[i] * (x_new[i] - x[i])).sum();
                if -decrease <= ROUNDING * fx.abs().max(1.0) && alpha == 1.0 {
                    // Even the full step promises less than f's rounding error:
                    // no decrease can be measured any more.
                    return result(x, fx, g, it, evaluations, BoxStatus::RelativeChange);
                }
                if x_new == x {
                    saw_finite = true; // the step vanished in rounding: not a numerical failure
                    break;
                }
                let f_new = f(&x_new, &mut g_new);
                evaluations += 1;
                if !finite(f_new, &g_new) {
                    alpha *= 0.1;
                    continue;
                }
                saw_finite = true;
                if f_new <= fx + 1e-4 * decrease {
                    accepted = true;
                    // Relative-change test, then the reduced BFGS update.
                    let rel = (fx - f_new) / fx.abs().max(f_new.abs()).max(1.0);
                    update_bfgs(&mut h, &x, &x_new, &g, &g_new, &free, &mut scaled, &mut h_is_identity);
                    x.copy_from_slice(&x_new);
                    g.copy_from_slice(&g_new);
                    fx = f_new;
                    if rel <= opts.ftol {
                        return result(x, fx, g, it + 1, evaluations, BoxStatus::RelativeChange);
                    }
                    break;
                }
                // Backtrack by safeguarded quadratic interpolation of φ(α) = f(x(α)).
                let dphi = decrease / alpha;
                let a_q = -dphi * alpha * alpha / (2.0 * (f_new - fx - dphi * alpha));
                alpha = if a_q.is_finite() { a_q.clamp(0.1 * alpha, 0.5 * alpha) } else { 0.5 * alpha };
            }
            if accepted {
                break;
            }
        }
        if !accepted {
            let status = if saw_finite { BoxStatus::LineSearchFailed } else { BoxStatus::NumericalError };
            return result(x, fx, g, it, evaluations, status);
        }
    }
    result(x, fx, g, opts.max_iterations, evaluations, BoxStatus::IterationLimit)
}

/// `d_F = −H_FF g_F`, `d_A = −g_A`.
fn direction(h: &Mat<f64>, g: &[f64], free: &[bool], d: &mut [f64]) {
    let n = g.len();
    for i in 0..n {
        d[i] = if free[i] { -(0..n).filter(|&j| free[j]).map(|j| h[(i, j)] * g[j]).sum::<f64>() } else { -g[i] };
    }
}

/// BFGS update of the inverse Hessian with the free parts of s and y:
/// `H ← (I − ρ s yᵀ) H (I − ρ y sᵀ) + ρ s sᵀ`, `ρ = 1/yᵀs` (Nocedal &
/// Wright eq. 6.17), after scaling H to `yᵀs/yᵀy · I` on the first update
/// (eq. 6.20).
#[allow(clippy::too_many_arguments)]
fn update_bfgs(
    h: &mut Mat<f64>,
    x: &[f64],
    x_new: &[f64],
    g: &[f64],
    g_new: &[f64],
    free: &[bool],
    scaled: &mut bool,
    h_is_identity: &mut bool,
) {
    let n = x.len();
    let s: Vec<f64> = (0..n).map(|i| if free[i] { x_new[i] - x[i] } else { 0.0 }).collect();
    let y: Vec<f64> = (0..n).map(|i| if free[i] { g_new[i] - g[i] } else { 0.0 }).collect();
    let sy: f64 = s.iter().zip(&y).map(|(a, b)| a * b).sum();
    let (ss, yy) = (s.iter().map(|v| v * v).sum::<f64>(), y.iter().map(|v| v * v).sum::<f64>());
    if sy.is_nan() || sy <= 1e-10 * (ss * yy).sqrt() {
        return;
    }
    if !*scaled {
        let gamma = sy / yy;
        *h = Mat::from_fn(n, n, |i, j| if i == j { gamma } else { 0.0 });
        *scaled = true;
    }
    let rho = 1.0 / sy;
    let hy: Vec<f64> = (0..n).map(|i| (0..n).map(|j| h[(i, j)] * y[j]).sum()).collect();
    let yhy: f64 = y.iter().zip(&hy).map(|(a, b)| a * b).sum();
    let c = rho * rho * yhy + rho;
    for i in 0..n {
        for j in 0..n {
            h[(i, j)] += c * s[i] * s[j] - rho * (s[i] * hy[j] + hy[i] * s[j]);
        }
    }
    *h_is_identity = false;
}
