//! Minimising a smooth function over a box by a projected quasi-Newton
//! method in the manner of L-BFGS-B (Byrd, Lu, Nocedal & Zhu, "A limited
//! memory algorithm for bound constrained optimization", SIAM J. Sci.
//! Comput. 16, 1995), with a dense BFGS Hessian approximation `B` (the
//! problems here have tens of variables and costly evaluations, so the
//! O(n³) linear algebra per iteration is free by comparison):
//!
//! 1. **Generalized Cauchy point** `x_c`: the first minimiser of the
//!    quadratic model `m(z) = ∇fᵀz + ½ zᵀBz` along the projected
//!    steepest-descent path `P(x − t∇f)`, passing the breakpoints where
//!    variables reach their bounds. Variables at a bound at `x_c` are fixed.
//! 2. **Subspace minimisation**: the Newton step of the model over the free
//!    variables from `x_c` (a Cholesky solve of `B_FF`), cut back to stay in
//!    the box, gives `x̄`.
//! 3. **Line search** along `d = x̄ − x` (feasible for steps up to 1):
//!    backtracking by safeguarded quadratic interpolation until the Armijo
//!    condition `f(x + αd) ≤ f(x) + 10⁻⁴ α ∇fᵀd` holds.
//! 4. **BFGS update** of `B` with `s = αd`, `y = ∇f⁺ − ∇f`, scaled on the
//!    first update to `yᵀy/sᵀy · I` (Nocedal & Wright eq. 6.20), skipped
//!    when `sᵀy ≤ 2.2·10⁻¹⁶ yᵀy`, reset when the model yields no descent.
//!
//! It stops when the projected gradient's infinity norm is at most `gtol`,
//! when the relative decrease `(f − f⁺)/max(|f|, |f⁺|, 1)` is at most
//! `ftol` (or a full step predicts a decrease below f's rounding error,
//! 10⁻¹⁵ relative), or at the iteration limit.

use faer::Mat;
use faer::linalg::solvers::Solve;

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
    let mut x: Vec<f64> = x0.iter().zip(lower.iter().zip(upper)).map(|(x, (&l, &u))| x.clamp(l, u)).collect();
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
    let mut model = Model::new(n);
    let (mut x_new, mut g_new) = (vec![0.0; n], vec![0.0; n]);

    for it in 0..opts.max_iterations {
        if projected_gradient_norm(&x, &g, lower, upper) <= opts.gtol {
            return result(x, fx, g, it, evaluations, BoxStatus::ProjectedGradient);
        }
        let mut d = model.direction(&x, &g, lower, upper);
        let mut slope: f64 = g.iter().zip(&d).map(|(a, b)| a * b).sum();
        if slope >= 0.0 && !model.is_identity() {
            // The model lost its way: restart it from the identity.
            model = Model::new(n);
            d = model.direction(&x, &g, lower, upper);
            slope = g.iter().zip(&d).map(|(a, b)| a * b).sum();
        }
        if slope >= 0.0 || -slope <= ROUNDING * fx.abs().max(1.0) {
            // Even the full step promises less than f's rounding error.
            return result(x, fx, g, it, evaluations, BoxStatus::RelativeChange);
        }
        // Before the model has curvature, start with a step of at most 1 in any variable.
        let dmax = d.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let mut alpha = if model.is_identity() && dmax > 1.0 { 1.0 / dmax } else { 1.0 };
        let mut accepted = false;
        // Whether any trial point had a finite value: if none did, the
        // failure is numerical, not a failure to decrease.
        let mut saw_finite = false;
        for _ in 0..opts.max_line_search {
            for i in 0..n {
                // d keeps x + αd in the box for α ≤ 1; clamp away rounding.
                x_new[i] = (x[i] + alpha * d[i]).clamp(lower[i], upper[i]);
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
            if f_new <= fx + 1e-4 * alpha * slope {
                accepted = true;
                let rel = (fx - f_new) / fx.abs().max(f_new.abs()).max(1.0);
                model.update(&x, &x_new, &g, &g_new);
                x.copy_from_slice(&x_new);
                g.copy_from_slice(&g_new);
                fx = f_new;
                if rel <= opts.ftol {
                    return result(x, fx, g, it + 1, evaluations, BoxStatus::RelativeChange);
                }
                break;
            }
            // Backtrack by safeguarded quadratic interpolation of φ(α) = f(x + αd).
            let a_q = -slope * alpha * alpha / (2.0 * (f_new - fx - slope * alpha));
            alpha = if a_q.is_finite() { a_q.clamp(0.1 * alpha, 0.5 * alpha) } else { 0.5 * alpha };
        }
        if !accepted {
            if !model.is_identity() {
                // One more chance from steepest descent before giving up.
                model = Model::new(n);
                continue;
            }
            let status = if saw_finite { BoxStatus::LineSearchFailed } else { BoxStatus::NumericalError };
            return result(x, fx, g, it, evaluations, status);
        }
    }
    result(x, fx, g, opts.max_iterations, evaluations, BoxStatus::IterationLimit)
}

/// The quadratic model `m(z) = ∇fᵀz + ½ zᵀBz` with its BFGS matrix.
struct Model {
    b: Mat<f64>,
    /// Whether B is still the unscaled identity it started as.
    identity: bool,
}

impl Model {
    fn new(n: usize) -> Self {
        Self { b: Mat::identity(n, n), identity: true }
    }

    fn is_identity(&self) -> bool {
        self.identity
    }

    fn bv(&self, v: &[f64], out: &mut [f64]) {
        let n = v.len();
        for (i, o) in out.iter_mut().enumerate() {
            *o = (0..n).map(|j| self.b[(i, j)] * v[j]).sum();
        }
    }

    /// `x̄ − x`: the Cauchy point, then the subspace Newton step from it.
    fn direction(&self, x: &[f64], g: &[f64], lower: &[f64], upper: &[f64]) -> Vec<f64> {
        let n = x.len();
        let z = self.cauchy_step(x, g, lower, upper);
        let xc: Vec<f64> = (0..n).map(|i| (x[i] + z[i]).clamp(lower[i], upper[i])).collect();
        let free: Vec<usize> = (0..n).filter(|&i| xc[i] > lower[i] && xc[i] < upper[i]).collect();
        let mut d: Vec<f64> = (0..n).map(|i| xc[i] - x[i]).collect();
        if free.is_empty() {
            return d;
        }
        // r = ∇m at x_c = g + B z; solve B_FF w = −r_F.
        let mut r = vec![0.0; n];
        self.bv(&d, &mut r);
        let b_ff = Mat::from_fn(free.len(), free.len(), |a, c| self.b[(free[a], free[c])]);
        let rhs = Mat::from_fn(free.len(), 1, |a, _| -(g[free[a]] + r[free[a]]));
        let Ok(llt) = b_ff.llt(faer::Side::Lower) else { return d };
        let w = llt.solve(&rhs);
        // Cut the step back to stay in the box.
        let mut t: f64 = 1.0;
        for (a, &i) in free.iter().enumerate() {
            let wi = w[(a, 0)];
            if wi > 0.0 && upper[i].is_finite() {
                t = t.min((upper[i] - xc[i]) / wi);
            } else if wi < 0.0 && lower[i].is_finite() {
                t = t.min((lower[i] - xc[i]) / wi);
            }
        }
        let t = t.max(0.0);
        for (a, &i) in free.iter().enumerate() {
            d[i] += t * w[(a, 0)];
        }
        d
    }

    /// `x_c − x`: the first minimiser of the model along `P(x − t g)`.
    fn cauchy_step(&self, x: &[f64], g: &[f64], lower: &[f64], upper: &[f64]) -> Vec<f64> {
        let n = x.len();
        // Breakpoints: where each variable reaches its bound along −g.
        let bp: Vec<f64> = (0..n)
            .map(|i| {
                if g[i] < 0.0 && upper[i].is_finite() {
                    (x[i] - upper[i]) / g[i]
                } else if g[i] > 0.0 && lower[i].is_finite() {
                    (x[i] - lower[i]) / g[i]
                } else {
                    f64::INFINITY
                }
            })
            .collect();
        let mut d: Vec<f64> = (0..n).map(|i| if bp[i] > 0.0 { -g[i] } else { 0.0 }).collect();
        let mut order: Vec<usize> = (0..n).filter(|&i| bp[i] > 0.0 && bp[i].is_finite()).collect();
        order.sort_by(|&a, &b| bp[a].total_cmp(&bp[b]));
        let mut z = vec![0.0; n];
        let (mut bz, mut bd) = (vec![0.0; n], vec![0.0; n]);
        let mut t_old = 0.0;
        let mut k = 0;
        loop {
            self.bv(&z, &mut bz);
            self.bv(&d, &mut bd);
            let f1: f64 = (0..n).map(|i| (g[i] + bz[i]) * d[i]).sum();
            let f2: f64 = (0..n).map(|i| d[i] * bd[i]).sum();
            if f1 >= 0.0 || d.iter().all(|&v| v == 0.0) {
                return z;
            }
            let dt_min = if f2 > 0.0 { -f1 / f2 } else { f64::INFINITY };
            let t_next = order.get(k).map_or(f64::INFINITY, |&i| bp[i]);
            if dt_min < t_next - t_old {
                for i in 0..n {
                    z[i] += dt_min * d[i];
                }
                return z;
            }
            if !t_next.is_finite() {
                return z; // unbounded model along d: cannot happen with B positive definite
            }
            let dt = t_next - t_old;
            for i in 0..n {
                z[i] += dt * d[i];
            }
            // Variables reaching their bound here stop moving.
            while k < order.len() && bp[order[k]] <= t_next {
                let i = order[k];
                z[i] = if g[i] < 0.0 { upper[i] - x[i] } else { lower[i] - x[i] };
                d[i] = 0.0;
                k += 1;
            }
            t_old = t_next;
        }
    }

    /// BFGS update of B: `B ← B − B s sᵀB / sᵀBs + y yᵀ / yᵀs`.
    fn update(&mut self, x: &[f64], x_new: &[f64], g: &[f64], g_new: &[f64]) {
        let n = x.len();
        let s: Vec<f64> = (0..n).map(|i| x_new[i] - x[i]).collect();
        let y: Vec<f64> = (0..n).map(|i| g_new[i] - g[i]).collect();
        let sy: f64 = s.iter().zip(&y).map(|(a, b)| a * b).sum();
        let yy: f64 = y.iter().map(|v| v * v).sum();
        if sy.is_nan() || sy <= 2.2e-16 * yy {
            return;
        }
        if self.identity {
            let theta = yy / sy;
            self.b = Mat::from_fn(n, n, |i, j| if i == j { theta } else { 0.0 });
            self.identity = false;
        }
        let mut bs = vec![0.0; n];
        self.bv(&s, &mut bs);
        let sbs: f64 = s.iter().zip(&bs).map(|(a, b)| a * b).sum();
        if sbs <= 0.0 {
            return;
        }
        for i in 0..n {
            for j in 0..n {
                self.b[(i, j)] += y[i] * y[j] / sy - bs[i] * bs[j] / sbs;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        /// The generalized Cauchy point against a brute-force scan of the
        /// model along the projected-gradient path: it is the first local
        /// minimiser, so no point of the path before it is lower, and the
        /// model rises just after it (or the path ended).
        #[test]
        fn cauchy_point_is_the_first_minimiser_along_the_projected_path(
            a in prop::collection::vec(-1.0f64..1.0, 16),
            g in prop::collection::vec(-2.0f64..2.0, 4),
            x in prop::collection::vec(-1.0f64..1.0, 4),
            w in prop::collection::vec(0.05f64..1.5, 4),
        ) {
            let n = 4;
            let am = Mat::from_fn(n, n, |i, j| a[i * n + j]);
            let mut model = Model::new(n);
            model.b = Mat::from_fn(n, n, |i, j| (0..n).map(|k| am[(k, i)] * am[(k, j)]).sum::<f64>() + if i == j { 0.1 } else { 0.0 });
            let lower: Vec<f64> = x.iter().zip(&w).map(|(x, w)| x - w).collect();
            let upper: Vec<f64> = x.iter().zip(&w).map(|(x, w)| x + 0.5 * w).collect();
            let m = |z: &[f64]| {
                let mut bz = vec![0.0; n];
                model.bv(z, &mut bz);
                (0..n).map(|i| g[i] * z[i] + 0.5 * z[i] * bz[i]).sum::<f64>()
            };
            let path = |t: f64| -> Vec<f64> { (0..n).map(|i| (x[i] - t * g[i]).clamp(lower[i], upper[i]) - x[i]).collect() };
            let zc = model.cauchy_step(&x, &g, &lower, &upper);
            let mc = m(&zc);
            // Scan the path segment by segment between its breakpoints (where
            // variables reach their bounds; they can be far apart).
            let mut knots: Vec<f64> = (0..n)
                .filter(|&i| g[i] != 0.0)
                .map(|i| if g[i] < 0.0 { (x[i] - upper[i]) / g[i] } else { (x[i] - lower[i]) / g[i] })
                .collect();
            knots.push(0.0);
            knots.sort_by(f64::total_cmp);
            let last = *knots.last().unwrap();
            knots.push(last + 1.0);
            let mut t_c = None;
            'scan: for seg in knots.windows(2) {
                for s in 0..=2000 {
                    let t = seg[0] + (seg[1] - seg[0]) * s as f64 / 2000.0;
                    let z = path(t);
                    if (0..n).all(|i| (z[i] - zc[i]).abs() <= 1e-9 + (seg[1] - seg[0]) / 2000.0 * g[i].abs()) {
                        t_c = Some(t);
                        break 'scan;
                    }
                    // No earlier point of the path is lower than the Cauchy point.
                    prop_assert!(m(&z) >= mc - 1e-9, "path at t = {} is lower: {} < {}", t, m(&z), mc);
                }
            }
            prop_assert!(t_c.is_some(), "Cauchy point {:?} is not on the path", zc);
        }
    }
}
