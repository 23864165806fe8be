//! The augmented Lagrangian outer loop (Nocedal & Wright, "Numerical
//! Optimization", 2nd ed., §17.3–17.4), with box bounds left to the inner
//! projected BFGS.
//!
//! Each constraint row `lᵢ ≤ cᵢ(x) ≤ uᵢ` contributes
//!
//! - an equality (`lᵢ = uᵢ`), residual `r = cᵢ − lᵢ`, multiplier `λ`:
//!   `−λ r + (μ/2) r²`, updated `λ ← λ − μ r` (eq. 17.39);
//! - for each finite side of an inequality, slack `s = cᵢ − lᵢ ≥ 0` or
//!   `s = uᵢ − cᵢ ≥ 0`, multiplier `λ ≥ 0`, the PHR (Rockafellar) term
//!   `ψ(s) = −λ s + (μ/2) s²` if `s ≤ λ/μ`, else `−λ²/(2μ)` (eq. 17.65),
//!   updated `λ ← max(λ − μ s, 0)`.
//!
//! The subproblem `min f + Σψ` over the box is solved to tolerance `ω`;
//! when the violation is below `η` the multipliers are updated and both
//! tolerances tightened, otherwise the penalty `μ` grows (Algorithm 17.4,
//! after Conn, Gould & Toint's LANCELOT). The solve converges when the
//! violation is at most `feas_tol` and the subproblem's projected gradient,
//! which is the projected gradient of the Lagrangian with the updated
//! multipliers, is at most `opt_tol`.
//!
//! Sign convention of the reported multipliers `y`: at a solution
//! `∇f = Σᵢ yᵢ ∇cᵢ` on the free variables; `yᵢ > 0` where the lower bound
//! of row i is active, `yᵢ < 0` where the upper one is.

use std::time::{Duration, Instant};

use faer::Mat;

use super::problem::Problem;
use super::projected_bfgs::{BoxOptions, BoxResult, BoxStatus, LineSearch, minimize_box};
use crate::{Error, Result};

/// Options of [`solve`].
#[derive(Clone, Copy, Debug)]
pub struct SolverOptions {
    /// Tolerance on the projected gradient of the Lagrangian (∞-norm).
    pub opt_tol: f64,
    /// Tolerance on the largest constraint violation.
    pub feas_tol: f64,
    /// Most outer (multiplier or penalty) iterations.
    pub max_outer: usize,
    /// Most BFGS iterations per subproblem.
    pub max_inner: usize,
    /// Relative-decrease tolerance of the subproblems. Once the
    /// subproblem tolerance ω is down to `opt_tol`, a subproblem stopped by
    /// it counts as stationary: with `inner_ftol > 0` a feasible solve can
    /// end [`Status::Converged`] with a projected gradient above `opt_tol`
    /// ([`SolveResult::projected_gradient`] says how far). The default, 0,
    /// stops only where f no longer changes at all (its rounding).
    pub inner_ftol: f64,
    /// The subproblems' line search.
    pub inner_line_search: LineSearch,
    /// The subproblems' quasi-Newton memory ([`BoxOptions::memory`]).
    pub inner_memory: usize,
    /// Initial penalty μ₀.
    pub penalty_initial: f64,
    /// Factor by which μ grows when the violation does not fall enough.
    pub penalty_growth: f64,
    /// Largest penalty; beyond it the problem is declared infeasible.
    pub penalty_max: f64,
    /// Record a [`TraceRow`] per outer iteration.
    pub trace: bool,
    /// Stop, with [`Status::DeadlinePassed`], before an outer iteration
    /// that would start after this (the first one always runs).
    pub deadline: Option<Instant>,
}

impl Default for SolverOptions {
    fn default() -> Self {
        Self {
            opt_tol: 1e-8,
            feas_tol: 1e-8,
            max_outer: 60,
            max_inner: 2000,
            inner_ftol: 0.0,
            inner_line_search: LineSearch::MoreThuente,
            inner_memory: 10,
            penalty_initial: 10.0,
            penalty_growth: 10.0,
            penalty_max: 1e12,
            trace: false,
            deadline: None,
        }
    }
}

impl SolverOptions {
    fn validate(&self) -> Result<()> {
        let positive = [
            ("opt_tol", self.opt_tol),
            ("feas_tol", self.feas_tol),
            ("penalty_initial", self.penalty_initial),
            ("penalty_max", self.penalty_max),
        ];
        for (name, value) in positive {
            if !(value > 0.0 && value.is_finite()) {
                return Err(Error::InvalidOption { name, value });
            }
        }
        if !(self.penalty_growth > 1.0 && self.penalty_growth.is_finite()) {
            return Err(Error::InvalidOption { name: "penalty_growth", value: self.penalty_growth });
        }
        if self.inner_ftol.is_nan() || self.inner_ftol < 0.0 {
            return Err(Error::InvalidOption { name: "inner_ftol", value: self.inner_ftol });
        }
        Ok(())
    }
}

/// A violated constraint row at the returned point.
#[derive(Clone, Debug, PartialEq)]
pub struct Violation {
    /// Name of the constraint.
    pub name: String,
    /// Output index within it.
    pub index: usize,
    /// By how much its bounds are missed.
    pub amount: f64,
}

/// How a solve ended.
#[derive(Clone, Debug, PartialEq)]
pub enum Status {
    /// Feasible within `feas_tol` and stationary within `opt_tol` (or, once
    /// the subproblem tolerance is `opt_tol`, stopped by the subproblem's
    /// relative decrease falling below `inner_ftol`: with the default 0, as
    /// stationary as the rounding of f lets the subproblem measure).
    Converged,
    /// Out of outer iterations while feasible but not yet stationary.
    IterationLimit,
    /// The constraints could not be met: the penalty reached its limit (or
    /// the iterations ran out) with these rows still violated.
    Infeasible {
        /// Violated rows, worst first.
        violated: Vec<Violation>,
    },
    /// A subproblem's line search failed before convergence.
    LineSearchFailed,
    /// A cost or constraint returned NaN or ∞ where the search could not avoid it.
    NumericalError,
    /// [`SolverOptions::deadline`] passed; the result is where the solve stood.
    DeadlinePassed,
}

/// One outer iteration, for diagnosis.
#[derive(Clone, Debug)]
pub struct TraceRow {
    /// Objective f at the subproblem's solution.
    pub objective: f64,
    /// Largest violation there.
    pub violation: f64,
    /// Penalty used.
    pub penalty: f64,
    /// Subproblem projected gradient.
    pub projected_gradient: f64,
    /// BFGS iterations of the subproblem.
    pub inner_iterations: usize,
    /// How the subproblem ended.
    pub inner_status: BoxStatus,
}

/// What [`solve`] returns.
#[derive(Clone, Debug)]
pub struct SolveResult {
    /// How it ended.
    pub status: Status,
    /// The final point (within the variable bounds).
    pub x: Vec<f64>,
    /// The objective `Σ costs` at `x`.
    pub objective: f64,
    /// Multipliers per constraint row (see the module docs for the sign).
    pub multipliers: Vec<f64>,
    /// Largest constraint violation at `x`.
    pub max_violation: f64,
    /// Projected gradient of the Lagrangian at `x` (∞-norm).
    pub projected_gradient: f64,
    /// Evaluations of the costs and constraints (each evaluates all of them at one point).
    pub evaluations: usize,
    /// BFGS iterations over all subproblems.
    pub inner_iterations: usize,
    /// Outer iterations.
    pub outer_iterations: usize,
    /// Wall time.
    pub time: Duration,
    /// Per outer iteration, if asked for.
    pub trace: Vec<TraceRow>,
}

impl SolveResult {
    /// True for [`Status::Converged`].
    pub fn converged(&self) -> bool {
        self.status == Status::Converged
    }
}

/// Constraint rows split by kind, with their multipliers.
struct Rows {
    lower: Vec<f64>,
    upper: Vec<f64>,
    /// Multiplier of the lower side (or of the equality).
    lam_lo: Vec<f64>,
    /// Multiplier of the upper side.
    lam_hi: Vec<f64>,
}

impl Rows {
    fn is_eq(&self, i: usize) -> bool {
        self.lower[i] == self.upper[i]
    }

    /// Σψ and its derivative w.r.t. each cᵢ.
    fn penalty(&self, c: &[f64], mu: f64, dpsi: &mut [f64]) -> f64 {
        let mut total = 0.0;
        for i in 0..c.len() {
            dpsi[i] = 0.0;
            if self.is_eq(i) {
                let r = c[i] - self.lower[i];
                total += -self.lam_lo[i] * r + 0.5 * mu * r * r;
                dpsi[i] = -self.lam_lo[i] + mu * r;
                continue;
            }
            if self.lower[i].is_finite() {
                let (v, d) = phr(c[i] - self.lower[i], self.lam_lo[i], mu);
                total += v;
                dpsi[i] += d;
            }
            if self.upper[i].is_finite() {
                let (v, d) = phr(self.upper[i] - c[i], self.lam_hi[i], mu);
                total += v;
                dpsi[i] -= d;
            }
        }
        total
    }

    fn update(&mut self, c: &[f64], mu: f64) {
        for (i, &ci) in c.iter().enumerate() {
            if self.is_eq(i) {
                self.lam_lo[i] -= mu * (ci - self.lower[i]);
                continue;
            }
            if self.lower[i].is_finite() {
                self.lam_lo[i] = (self.lam_lo[i] - mu * (ci - self.lower[i])).max(0.0);
            }
            if self.upper[i].is_finite() {
                self.lam_hi[i] = (self.lam_hi[i] - mu * (self.upper[i] - ci)).max(0.0);
            }
        }
    }

    fn violation(&self, i: usize, c: f64) -> f64 {
        (self.lower[i] - c).max(c - self.upper[i]).max(0.0)
    }

    /// Feasibility and complementarity of row i (as ALGENCAN's stopping
    /// test): `|min(s, λ/μ)|` for each inequality side with slack s, so
    /// that an inactive side still carrying a multiplier counts as well
    /// as a violated one.
    fn kkt_violation(&self, i: usize, c: f64, mu: f64) -> f64 {
        if self.is_eq(i) {
            return (c - self.lower[i]).abs();
        }
        let mut v: f64 = 0.0;
        if self.lower[i].is_finite() {
            v = v.max((c - self.lower[i]).min(self.lam_lo[i] / mu).abs());
        }
        if self.upper[i].is_finite() {
            v = v.max((self.upper[i] - c).min(self.lam_hi[i] / mu).abs());
        }
        v
    }

    fn multipliers(&self) -> Vec<f64> {
        (0..self.lower.len())
            .map(|i| if self.is_eq(i) { self.lam_lo[i] } else { self.lam_lo[i] - self.lam_hi[i] })
            .collect()
    }
}

/// PHR term and its derivative for a slack `s ≥ 0`.
fn phr(s: f64, lam: f64, mu: f64) -> (f64, f64) {
    if s - lam / mu <= 0.0 { (-lam * s + 0.5 * mu * s * s, -lam + mu * s) } else { (-lam * lam / (2.0 * mu), 0.0) }
}

/// Evaluates f, c and their derivatives at one point.
struct Evaluator<'a> {
    problem: &'a Problem,
    grad: Vec<f64>,
    c: Vec<f64>,
    jac: Mat<f64>,
    dpsi: Vec<f64>,
    count: usize,
    last_x: Vec<f64>,
    last_f: f64,
}

impl<'a> Evaluator<'a> {
    fn new(problem: &'a Problem) -> Self {
        let (n, m) = (problem.num_vars(), problem.num_constraint_rows());
        Self {
            problem,
            grad: vec![0.0; n],
            c: vec![0.0; m],
            jac: Mat::zeros(m, n),
            dpsi: vec![0.0; m],
            count: 0,
            last_x: Vec::new(),
            last_f: f64::NAN,
        }
    }

    /// f(x) into self.grad and the constraints into self.c / self.jac.
    /// Evaluating the point evaluated last is free: the solver asks for the
    /// constraints at the subproblem's solution, which its search evaluated.
    fn eval(&mut self, x: &[f64]) -> f64 {
        if self.last_x == x {
            return self.last_f;
        }
        self.count += 1;
        // Sizes are right by construction; an error here is a bug, reported as NaN.
        let mut f = self.problem.eval_cost(x, &mut self.grad).unwrap_or(f64::NAN);
        if !self.c.is_empty() && self.problem.eval_constraints(x, &mut self.c, &mut self.jac).is_err() {
            f = f64::NAN;
        }
        self.last_x.clear();
        self.last_x.extend_from_slice(x);
        self.last_f = f;
        f
    }

    /// The augmented Lagrangian and its gradient.
    fn lagrangian(&mut self, x: &[f64], rows: &Rows, mu: f64, grad: &mut [f64]) -> f64 {
        let f = self.eval(x);
        let psi = rows.penalty(&self.c, mu, &mut self.dpsi);
        grad.copy_from_slice(&self.grad);
        for (i, &d) in self.dpsi.iter().enumerate() {
            if d != 0.0 {
                for (j, g) in grad.iter_mut().enumerate() {
                    *g += d * self.jac[(i, j)];
                }
            }
        }
        if !self.c.iter().all(|v| v.is_finite()) {
            return f64::NAN;
        }
        f + psi
    }
}

/// Minimises `problem` from `x0`. `Err` only for misuse (wrong length of
/// `x0`, bad options); every outcome of the solve is in the result's
/// [`Status`].
pub fn solve(problem: &Problem, x0: &[f64], opts: &SolverOptions) -> Result<SolveResult> {
    opts.validate()?;
    if x0.len() != problem.num_vars() {
        return Err(Error::SizeMismatch { what: "x0".into(), expected: problem.num_vars(), got: x0.len() });
    }
    let start = Instant::now();
    let (lower, upper) = problem.constraint_bounds();
    let m = lower.len();
    let mut rows = Rows { lam_lo: vec![0.0; m], lam_hi: vec![0.0; m], lower, upper };
    let mut ev = Evaluator::new(problem);
    let (xl, xu) = (problem.lower(), problem.upper());

    let mut mu = opts.penalty_initial;
    let mut omega = 1.0 / mu;
    let mut eta = 1.0 / mu.powf(0.1);
    // Within the variable bounds from the start (also what `max_outer = 0` returns).
    let mut x: Vec<f64> = x0.iter().zip(xl.iter().zip(xu)).map(|(v, (l, u))| v.clamp(*l, *u)).collect();
    let mut trace = Vec::new();
    let mut inner_iterations = 0;
    let mut last: Option<BoxResult> = None;
    let mut outer = 0;
    let mut status = None;

    while outer < opts.max_outer {
        if outer > 0 && opts.deadline.is_some_and(|d| Instant::now() >= d) {
            status = Some(Status::DeadlinePassed);
            break;
        }
        outer += 1;
        let box_opts = BoxOptions {
            max_iterations: opts.max_inner,
            gtol: if m == 0 { opts.opt_tol } else { omega.max(opts.opt_tol) },
            ftol: opts.inner_ftol,
            memory: opts.inner_memory,
            line_search: opts.inner_line_search,
            ..BoxOptions::default()
        };
        let r = minimize_box(|x, g| ev.lagrangian(x, &rows, mu, g), &x, xl, xu, &box_opts);
        inner_iterations += r.iterations;
        x.clone_from(&r.x);
        // Constraint values at the subproblem's solution.
        let objective = ev.eval(&x);
        let violation = (0..m).map(|i| rows.violation(i, ev.c[i])).fold(0.0, f64::max);
        let kkt = (0..m).map(|i| rows.kkt_violation(i, ev.c[i], mu)).fold(0.0, f64::max);
        if opts.trace {
            trace.push(TraceRow {
                objective,
                violation,
                penalty: mu,
                projected_gradient: r.projected_gradient,
                inner_iterations: r.iterations,
                inner_status: r.status,
            });
        }
        let inner_status = r.status;
        last = Some(r);
        if inner_status == BoxStatus::NumericalError || !objective.is_finite() {
            status = Some(Status::NumericalError);
            break;
        }
        let stationary = last.as_ref().is_some_and(|r| r.projected_gradient <= opts.opt_tol);
        if m == 0 {
            status = Some(match inner_status {
                BoxStatus::ProjectedGradient | BoxStatus::RelativeChange => Status::Converged,
                BoxStatus::IterationLimit => Status::IterationLimit,
                BoxStatus::LineSearchFailed if stationary => Status::Converged,
                _ => Status::LineSearchFailed,
            });
            break;
        }
        if kkt <= eta.max(opts.feas_tol) {
            // Stationary, or as stationary as rounding lets the subproblem
            // tell once its tolerance is down to opt_tol.
            let at_precision = inner_status == BoxStatus::RelativeChange && omega <= opts.opt_tol;
            if kkt <= opts.feas_tol && (stationary || at_precision) {
                rows.update(&ev.c, mu);
                status = Some(Status::Converged);
                break;
            }
            if inner_status == BoxStatus::LineSearchFailed && omega <= opts.opt_tol {
                rows.update(&ev.c, mu);
                status = Some(Status::LineSearchFailed);
                break;
            }
            rows.update(&ev.c, mu);
            eta = (eta / mu.powf(0.9)).max(opts.feas_tol);
            omega = (omega / mu).max(opts.opt_tol);
        } else {
            if mu >= opts.penalty_max {
                break;
            }
            mu = (mu * opts.penalty_growth).min(opts.penalty_max);
            eta = 1.0 / mu.powf(0.1);
            omega = 1.0 / mu;
        }
    }

    let objective = ev.eval(&x);
    let violations: Vec<(usize, f64)> = (0..m).map(|i| (i, rows.violation(i, ev.c[i]))).collect();
    let max_violation = violations.iter().map(|v| v.1).fold(0.0, f64::max);
    let status = status.unwrap_or_else(|| {
        if max_violation > opts.feas_tol {
            let mut violated: Vec<Violation> = violations
                .iter()
                .filter(|v| v.1 > opts.feas_tol)
                .map(|&(row, amount)| {
                    let (name, index) = problem.row_name(row).unwrap_or(("?", row));
                    Violation { name: name.to_string(), index, amount }
                })
                .collect();
            violated.sort_by(|a, b| b.amount.total_cmp(&a.amount));
            Status::Infeasible { violated }
        } else {
            Status::IterationLimit
        }
    });
    Ok(SolveResult {
        status,
        x,
        objective,
        multipliers: rows.multipliers(),
        max_violation,
        projected_gradient: last.map_or(f64::NAN, |r| r.projected_gradient),
        evaluations: ev.count,
        inner_iterations,
        outer_iterations: outer,
        time: start.elapsed(),
        trace,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::solver::{FnConstraint, FnCost};

    /// The augmented Lagrangian's gradient against central differences, with
    /// an equality, a lower-only, an upper-only and a two-sided row, at
    /// random points, multipliers and penalties (away from the PHR kinks,
    /// where the Lagrangian is only once differentiable).
    #[test]
    fn augmented_lagrangian_gradient_matches_central_differences() {
        let mut p = Problem::new(3);
        p.add_cost(
            "f",
            FnCost::new(3, |x, g| {
                g.copy_from_slice(&[2.0 * x[0] + x[1], x[0] + 3.0 * x[1] * x[1], x[2].cos()]);
                x[0] * x[0] + x[0] * x[1] + x[1].powi(3) + x[2].sin()
            }),
            &[0, 1, 2],
        )
        .unwrap();
        p.add_constraint(
            "rows",
            FnConstraint::new(3, 4, |x, c, j| {
                c.copy_from_slice(&[x[0] * x[1], x[1] + x[2] * x[2], x[0].exp(), x[0] - x[2]]);
                j.copy_from_slice(&[x[1], x[0], 0.0, 0.0, 1.0, 2.0 * x[2], x[0].exp(), 0.0, 0.0, 1.0, 0.0, -1.0]);
            }),
            &[0, 1, 2],
            &[0.5, -1.0, f64::NEG_INFINITY, -0.2],
            &[0.5, f64::INFINITY, 1.5, 0.3],
        )
        .unwrap();
        let (lower, upper) = p.constraint_bounds();
        let mut state = 12345u64;
        let mut rnd = move || {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (state >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        for _ in 0..200 {
            let x = [rnd(), rnd(), rnd()];
            let mu = 10f64.powf(2.0 * rnd() + 1.0);
            let rows = Rows {
                lower: lower.clone(),
                upper: upper.clone(),
                lam_lo: (0..4).map(|_| rnd().abs() * 3.0).collect(),
                lam_hi: (0..4).map(|_| rnd().abs() * 3.0).collect(),
            };
            let mut ev = Evaluator::new(&p);
            let mut g = [0.0; 3];
            ev.lagrangian(&x, &rows, mu, &mut g);
            let h = 1e-6;
            for k in 0..3 {
                let (mut xp, mut xm) = (x, x);
                xp[k] += h;
                xm[k] -= h;
                let mut dummy = [0.0; 3];
                let fd =
                    (ev.lagrangian(&xp, &rows, mu, &mut dummy) - ev.lagrangian(&xm, &rows, mu, &mut dummy)) / (2.0 * h);
                assert!((g[k] - fd).abs() < 1e-4 * (1.0 + fd.abs()), "x {x:?} mu {mu}: d/dx{k} {} vs {fd}", g[k]);
            }
        }
    }
}
