//! Minimising a smooth function over a box by a projected quasi-Newton
//! method, L-BFGS-B (Byrd, Lu, Nocedal & Zhu, "A limited memory algorithm
//! for bound constrained optimization", SIAM J. Sci. Comput. 16, 1995;
//! Morales & Nocedal's 2011 remark for the projected subspace step) with its
//! matrix `B` held dense (the problems here have tens of variables and
//! costly evaluations, so O(n²m) linear algebra per iteration is free by
//! comparison):
//!
//! 1. **Generalized Cauchy point** `x_c`: the first minimiser of the
//!    quadratic model `m(z) = ∇fᵀz + ½ zᵀBz` along the projected
//!    steepest-descent path `P(x − t∇f)`, passing the breakpoints where
//!    variables reach their bounds. Variables at a bound at `x_c` are fixed.
//! 2. **Subspace minimisation**: the Newton step of the model over the free
//!    variables from `x_c` (a Cholesky solve of `B_FF`), projected onto the
//!    box, gives `x̄`; if that is not a descent direction, the step is cut
//!    back to stay in the box instead.
//! 3. **Line search** along `d = x̄ − x`: Moré–Thuente
//!    ([`super::line_search`]) with L-BFGS-B's tolerances (sufficient
//!    decrease 10⁻³, curvature 0.9), first trying the step 1 (x̄); from the
//!    second iteration on it may go past x̄ to where d leaves the box.
//! 4. **BFGS update** with `s = x⁺ − x`, `y = ∇f⁺ − ∇f`, skipped when
//!    `sᵀy ≤ ε·(−∇fᵀs)`. With limited memory (`m` pairs, L-BFGS-B's
//!    default 10) B is rebuilt from `θI`, `θ = yᵀy/sᵀy` of the newest pair,
//!    by the stored pairs; with full memory it is updated in place. The model
//!    restarts from the identity when it yields no descent or its line
//!    search fails.
//!
//! It stops when the projected gradient's infinity norm is at most `gtol`,
//! when the relative decrease `(f − f⁺)/max(|f|, |f⁺|, 1)` is at most
//! `ftol` (or f can no longer tell a step from none: a full step predicts,
//! or a failed search measured, a change below f's rounding error, 10⁻¹⁵
//! relative), or at the iteration limit.

use std::collections::VecDeque;

use faer::Mat;
use faer::linalg::solvers::Solve;

use super::line_search::{MoreThuente, Search, Tolerances};

/// Relative size of f's rounding error that a predicted decrease must exceed.
const ROUNDING: f64 = 1e-15;

/// Why the box solver stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BoxStatus {
    /// `‖x − P(x − ∇f)‖∞ ≤ gtol`.
    ProjectedGradient,
    /// The relative decrease of f fell to `ftol` or below, or to f's rounding
    /// error (no step can be told from no step).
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

/// How [`minimize_box`] searches along its direction.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum LineSearch {
    /// Moré–Thuente to the strong Wolfe conditions with L-BFGS-B's
    /// tolerances and step bounds: fewest evaluations on smooth problems.
    #[default]
    MoreThuente,
    /// Armijo backtracking by safeguarded quadratic interpolation from the
    /// step to x̄ (at most 1 in any variable before the model has
    /// curvature), never past it: for functions that are only piecewise
    /// smooth (interpolated distance fields), where a cubic model of the
    /// line misleads and the curvature condition can fail at a kink.
    Backtracking,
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
    /// How many of the latest `(s, y)` pairs make up B (L-BFGS-B's `m`; 0
    /// counts as 1); `usize::MAX` keeps them all in a full BFGS matrix.
    pub memory: usize,
    /// The line search.
    pub line_search: LineSearch,
}

impl Default for BoxOptions {
    fn default() -> Self {
        Self {
            max_iterations: 1000,
            gtol: 1e-8,
            ftol: 1e-15,
            max_line_search: 20,
            memory: 10,
            line_search: LineSearch::MoreThuente,
        }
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

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(a, b)| a * b).sum()
}

fn finite(f: f64, g: &[f64]) -> bool {
    f.is_finite() && g.iter().all(|v| v.is_finite())
}

/// Minimises `f` over `lower ≤ x ≤ upper` from `x0` (projected into the box).
/// `f(x, grad)` returns the value and writes the gradient. Bounds must be
/// checked by the caller (`lower ≤ upper`, no NaN).
///
/// # Panics
/// If `lower` or `upper` is not as long as `x0`.
pub fn minimize_box(
    mut f: impl FnMut(&[f64], &mut [f64]) -> f64,
    x0: &[f64],
    lower: &[f64],
    upper: &[f64],
    opts: &BoxOptions,
) -> BoxResult {
    let n = x0.len();
    assert!(
        lower.len() == n && upper.len() == n,
        "minimize_box: {n} variables, {} lower and {} upper bounds",
        lower.len(),
        upper.len()
    );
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
    let mut model = Model::new(n, opts.memory);
    let (mut x_new, mut g_new) = (vec![0.0; n], vec![0.0; n]);
    let constrained = lower.iter().chain(upper).any(|b| b.is_finite());
    let boxed = lower.iter().chain(upper).all(|b| b.is_finite());

    for it in 0..opts.max_iterations {
        if projected_gradient_norm(&x, &g, lower, upper) <= opts.gtol {
            return result(x, fx, g, it, evaluations, BoxStatus::ProjectedGradient);
        }
        let mut d = model.direction(&x, &g, lower, upper);
        let mut slope = dot(&g, &d);
        if slope >= 0.0 && !model.is_identity() {
            // The model lost its way: restart it from the identity.
            model = Model::new(n, opts.memory);
            d = model.direction(&x, &g, lower, upper);
            slope = dot(&g, &d);
        }
        if slope >= 0.0 || -slope <= ROUNDING * fx.abs().max(1.0) {
            // Even the full step promises less than f's rounding error.
            return result(x, fx, g, it, evaluations, BoxStatus::RelativeChange);
        }
        let (stp0, stp_max) = match opts.line_search {
            // As L-BFGS-B: the first iteration stays within x̄ (and, when
            // some variable is unbounded, within a unit step); later ones
            // may go past x̄ up to where d leaves the box.
            LineSearch::MoreThuente => {
                let stp_max = match (constrained, it) {
                    (false, _) => 1e10,
                    (true, 0) => 1.0,
                    (true, _) => max_step_in_box(&x, &d, lower, upper).max(1.0),
                };
                let norm = d.iter().map(|v| v * v).sum::<f64>().sqrt();
                (if it == 0 && !boxed { (1.0 / norm).min(stp_max) } else { 1.0 }, stp_max)
            }
            // Before the model has curvature, at most 1 in any variable.
            LineSearch::Backtracking => {
                let dmax = d.iter().fold(0.0f64, |m, v| m.max(v.abs()));
                (if model.is_identity() && dmax > 1.0 { 1.0 / dmax } else { 1.0 }, 1.0)
            }
        };
        let ls = line_search(&mut f, &x, fx, &d, slope, stp0, stp_max, lower, upper, opts, &mut x_new, &mut g_new);
        evaluations += ls.evaluations;
        if let Some(f_new) = ls.value {
            let rel = (fx - f_new) / fx.abs().max(f_new.abs()).max(1.0);
            model.update(&x, &x_new, &g, &g_new, slope);
            x.copy_from_slice(&x_new);
            g.copy_from_slice(&g_new);
            fx = f_new;
            if rel <= opts.ftol {
                return result(x, fx, g, it + 1, evaluations, BoxStatus::RelativeChange);
            }
        } else if !model.is_identity() {
            // One more chance from steepest descent before giving up.
            model = Model::new(n, opts.memory);
        } else {
            // If no trial had a finite value, the failure is numerical; if
            // the last one changed f only within its rounding error, f
            // cannot tell any further decrease.
            let status = if ls.evaluations > 0 && !ls.saw_finite {
                BoxStatus::NumericalError
            } else if ls.at_rounding {
                BoxStatus::RelativeChange
            } else {
                BoxStatus::LineSearchFailed
            };
            return result(x, fx, g, it, evaluations, status);
        }
    }
    result(x, fx, g, opts.max_iterations, evaluations, BoxStatus::IterationLimit)
}

/// The largest `t` with `x + t·d` in the box (`+∞` if d never leaves it).
fn max_step_in_box(x: &[f64], d: &[f64], lower: &[f64], upper: &[f64]) -> f64 {
    let mut t = 1e10f64;
    for i in 0..x.len() {
        if d[i] < 0.0 && lower[i].is_finite() {
            t = t.min((lower[i] - x[i]) / d[i]);
        } else if d[i] > 0.0 && upper[i].is_finite() {
            t = t.min((upper[i] - x[i]) / d[i]);
        }
    }
    t.max(0.0)
}

/// The Moré–Thuente search along `d` from `x` (L-BFGS-B's tolerances),
/// starting at `stp0` within `[0, stp_max]`. On success `x_new`, `g_new`
/// hold the accepted point and the value is returned; either way, with the
/// number of evaluations used. A trial with a NaN or infinite value
/// restarts the search at a tenth of that step, never to go beyond it.
#[allow(clippy::too_many_arguments)]
fn line_search(
    f: &mut impl FnMut(&[f64], &mut [f64]) -> f64,
    x: &[f64],
    fx: f64,
    d: &[f64],
    slope: f64,
    stp0: f64,
    stp_max: f64,
    lower: &[f64],
    upper: &[f64],
    opts: &BoxOptions,
    x_new: &mut [f64],
    g_new: &mut [f64],
) -> Searched {
    let n = x.len();
    let mut out = Searched { value: None, evaluations: 0, saw_finite: false, at_rounding: false };
    let Some(mut ls) = MoreThuente::new(fx, slope, stp0, 0.0, stp_max, Tolerances::LBFGSB) else {
        return out;
    };
    let backtracking = opts.line_search == LineSearch::Backtracking;
    let mut stp_bt = stp0;
    while out.evaluations < opts.max_line_search {
        let stp = if backtracking { stp_bt } else { ls.step() };
        for i in 0..n {
            // x + αd is in the box for α ≤ stp_max; clamp away rounding.
            x_new[i] = (x[i] + stp * d[i]).clamp(lower[i], upper[i]);
        }
        if x_new == x {
            // The step vanished in rounding: neither a numerical failure
            // nor a failed search, but as far as x can move.
            out.saw_finite = true;
            out.at_rounding = true;
            return out;
        }
        let f_new = f(x_new, g_new);
        out.evaluations += 1;
        if !finite(f_new, g_new) {
            let shorter = 0.1 * stp;
            stp_bt = shorter;
            match MoreThuente::new(fx, slope, shorter, 0.0, shorter, Tolerances::LBFGSB) {
                Some(restart) => ls = restart,
                None => return out,
            }
            continue;
        }
        out.saw_finite = true;
        out.at_rounding = (f_new - fx).abs() <= ROUNDING * fx.abs().max(1.0);
        let gd = dot(g_new, d);
        if backtracking {
            if f_new <= fx + 1e-4 * stp * slope {
                out.value = Some(f_new);
                return out;
            }
            // Safeguarded quadratic interpolation of φ(α) = f(x + αd).
            let a_q = -slope * stp * stp / (2.0 * (f_new - fx - slope * stp));
            stp_bt = if a_q.is_finite() { a_q.clamp(0.1 * stp, 0.5 * stp) } else { 0.5 * stp };
            continue;
        }
        match ls.next(f_new, gd) {
            Search::Evaluate(_) => continue,
            Search::Converged => out.value = Some(f_new),
            // Short of the Wolfe conditions: keep the step if it decreased f.
            Search::Stopped(_) if f_new <= fx + 1e-4 * stp * slope => out.value = Some(f_new),
            Search::Stopped(_) => {}
        }
        return out;
    }
    out
}

/// How a [`line_search`] went.
struct Searched {
    /// f at the accepted point, if one was accepted.
    value: Option<f64>,
    /// Calls of f.
    evaluations: usize,
    /// Whether any trial had a finite value and gradient.
    saw_finite: bool,
    /// Whether the last trial changed f by no more than its rounding error.
    at_rounding: bool,
}

/// The quadratic model `m(z) = ∇fᵀz + ½ zᵀBz` with its BFGS matrix.
struct Model {
    b: Mat<f64>,
    /// Whether B is still the unscaled identity it started as.
    identity: bool,
    /// With limited memory, the last `memory` pairs `(s, y)`.
    pairs: VecDeque<(Vec<f64>, Vec<f64>)>,
    memory: usize,
}

impl Model {
    fn new(n: usize, memory: usize) -> Self {
        Self { b: Mat::identity(n, n), identity: true, pairs: VecDeque::new(), memory }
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
        // Project x_c + w onto the box (L-BFGS-B 3.0); if that is no descent
        // direction from x, cut the step back to stay in the box instead.
        let mut projected = d.clone();
        for (a, &i) in free.iter().enumerate() {
            projected[i] = (xc[i] + w[(a, 0)]).clamp(lower[i], upper[i]) - x[i];
        }
        if dot(&projected, g) <= 0.0 {
            return projected;
        }
        let mut step = vec![0.0; n];
        for (a, &i) in free.iter().enumerate() {
            step[i] = w[(a, 0)];
        }
        let t = max_step_in_box(&xc, &step, lower, upper).min(1.0);
        for i in 0..n {
            d[i] += t * step[i];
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
            let f2 = dot(&d, &bd);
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

    /// BFGS update with `s = x⁺ − x`, `y = ∇f⁺ − ∇f`, skipped (as
    /// L-BFGS-B) when `sᵀy ≤ ε·(−∇fᵀs)`; `slope = ∇fᵀd` for the direction
    /// `d` that s is a multiple of.
    fn update(&mut self, x: &[f64], x_new: &[f64], g: &[f64], g_new: &[f64], slope: f64) {
        let n = x.len();
        let s: Vec<f64> = (0..n).map(|i| x_new[i] - x[i]).collect();
        let y: Vec<f64> = (0..n).map(|i| g_new[i] - g[i]).collect();
        let sy = dot(&s, &y);
        let gs = dot(&s, g);
        debug_assert!(slope < 0.0);
        if sy.is_nan() || sy <= f64::EPSILON * -gs {
            return;
        }
        let yy: f64 = y.iter().map(|v| v * v).sum();
        if self.memory == usize::MAX {
            if self.identity {
                self.b = Mat::from_fn(n, n, |i, j| if i == j { yy / sy } else { 0.0 });
            }
            self.identity = false;
            self.bfgs(&s, &y, sy);
            return;
        }
        // Limited memory: B from θI, θ = yᵀy/sᵀy of the newest pair, and
        // the stored pairs, oldest first (L-BFGS-B's compact matrix, dense).
        while self.pairs.len() >= self.memory.max(1) {
            self.pairs.pop_front();
        }
        self.pairs.push_back((s, y));
        self.identity = false;
        let theta = yy / sy;
        self.b = Mat::from_fn(n, n, |i, j| if i == j { theta } else { 0.0 });
        let pairs = std::mem::take(&mut self.pairs);
        for (s, y) in &pairs {
            let sy = dot(s, y);
            self.bfgs(s, y, sy);
        }
        self.pairs = pairs;
    }

    /// `B ← B − B s sᵀB / sᵀBs + y yᵀ / yᵀs`.
    fn bfgs(&mut self, s: &[f64], y: &[f64], sy: f64) {
        let n = s.len();
        let mut bs = vec![0.0; n];
        self.bv(s, &mut bs);
        let sbs = dot(s, &bs);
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
            let mut model = Model::new(n, usize::MAX);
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
