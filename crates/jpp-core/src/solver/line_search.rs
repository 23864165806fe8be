//! The Moré–Thuente line search (J. J. Moré and D. J. Thuente, "Line search
//! algorithms with guaranteed sufficient decrease", ACM TOMS 20, 1994), as
//! MINPACK-2's `dcsrch`/`dcstep` state it and L-BFGS-B uses it.
//!
//! It looks for a step `α` in `[α_min, α_max]` that satisfies the strong
//! Wolfe conditions on `φ(α) = f(x + αd)`:
//!
//! ```text
//! φ(α) ≤ φ(0) + ftol·α·φ'(0)        (sufficient decrease)
//! |φ'(α)| ≤ gtol·|φ'(0)|            (curvature)
//! ```
//!
//! keeping an interval of uncertainty that, once it brackets a step, shrinks
//! by safeguarded cubic and quadratic interpolation. It is driven by
//! reverse communication: [`MoreThuente::new`] takes `φ(0)`, `φ'(0)` and the
//! first trial step; each [`MoreThuente::next`] takes `φ` and `φ'` at the
//! step last asked for and answers with the next step to evaluate or with
//! the end of the search.

/// What the search wants after a trial.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Search {
    /// Evaluate `φ` and `φ'` at this step and call [`MoreThuente::next`].
    Evaluate(f64),
    /// The last step satisfies both conditions.
    Converged,
    /// The search cannot do better than the last step ([`Stop`] says why);
    /// the step may still satisfy sufficient decrease, so the caller checks.
    Stopped(Stop),
}

/// Why the search stopped short of the strong Wolfe conditions.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stop {
    /// Rounding errors prevent progress (the trial fell outside the interval).
    Rounding,
    /// The interval of uncertainty is narrower than `xtol` relative.
    Xtol,
    /// The step is at `α_max` and still decreasing.
    StepMax,
    /// The step is at `α_min` and still not a decrease.
    StepMin,
}

/// Tolerances of the search.
#[derive(Clone, Copy, Debug)]
pub struct Tolerances {
    /// Sufficient-decrease constant (`μ` in the paper).
    pub ftol: f64,
    /// Curvature constant (`η` in the paper).
    pub gtol: f64,
    /// Relative width of the interval of uncertainty at which to stop.
    pub xtol: f64,
}

impl Tolerances {
    /// L-BFGS-B's: `ftol = 10⁻³`, `gtol = 0.9`, `xtol = 0.1`.
    pub const LBFGSB: Tolerances = Tolerances { ftol: 1e-3, gtol: 0.9, xtol: 0.1 };
}

const XTRAPL: f64 = 1.1;
const XTRAPU: f64 = 4.0;

/// One end of the interval of uncertainty: step, value, derivative.
#[derive(Clone, Copy, Debug)]
struct End {
    t: f64,
    f: f64,
    d: f64,
}

/// State of one line search.
#[derive(Clone, Debug)]
pub struct MoreThuente {
    tol: Tolerances,
    stp_min: f64,
    stp_max: f64,
    f0: f64,
    /// `ftol·φ'(0)`.
    gtest: f64,
    /// Whether the interval brackets a minimiser.
    bracketed: bool,
    /// Stage 1 works on `ψ(α) = φ(α) − ftol·α·φ'(0)`; stage 2 on `φ`.
    stage2: bool,
    width: f64,
    width1: f64,
    /// The best step so far.
    x: End,
    /// The other end of the interval.
    y: End,
    lo: f64,
    hi: f64,
    stp: f64,
}

impl MoreThuente {
    /// Starts a search from `φ(0) = f0` with slope `g0 < 0`, first trying
    /// `stp` in `[stp_min, stp_max]`. Returns `None` when the input cannot
    /// start a search (`g0 ≥ 0`, `stp` outside the range, NaN).
    pub fn new(f0: f64, g0: f64, stp: f64, stp_min: f64, stp_max: f64, tol: Tolerances) -> Option<Self> {
        // Negated comparisons so that NaN fails them too.
        let valid = g0 < 0.0 && f0.is_finite() && stp >= stp_min && stp <= stp_max && stp_min >= 0.0;
        if !valid {
            return None;
        }
        let start = End { t: 0.0, f: f0, d: g0 };
        Some(Self {
            tol,
            stp_min,
            stp_max,
            f0,
            gtest: tol.ftol * g0,
            bracketed: false,
            stage2: false,
            width: stp_max - stp_min,
            width1: 2.0 * (stp_max - stp_min),
            x: start,
            y: start,
            lo: 0.0,
            hi: stp + XTRAPU * stp,
            stp,
        })
    }

    /// The step the search last asked for.
    pub fn step(&self) -> f64 {
        self.stp
    }

    /// Takes `φ(α) = f` and `φ'(α) = g` at the last step asked for.
    pub fn next(&mut self, f: f64, g: f64) -> Search {
        let stp = self.stp;
        let ftest = self.f0 + stp * self.gtest;
        let g0 = self.gtest / self.tol.ftol;
        if !self.stage2 && f <= ftest && g >= 0.0 {
            self.stage2 = true;
        }
        // Warnings first, then convergence, as dcsrch.
        let mut stop = None;
        if self.bracketed && (stp <= self.lo || stp >= self.hi) {
            stop = Some(Stop::Rounding);
        }
        if self.bracketed && self.hi - self.lo <= self.tol.xtol * self.hi {
            stop = Some(Stop::Xtol);
        }
        if stp == self.stp_max && f <= ftest && g <= self.gtest {
            stop = Some(Stop::StepMax);
        }
        if stp == self.stp_min && (f > ftest || g >= self.gtest) {
            stop = Some(Stop::StepMin);
        }
        if f <= ftest && g.abs() <= self.tol.gtol * -g0 {
            return Search::Converged;
        }
        if let Some(stop) = stop {
            return Search::Stopped(stop);
        }

        let trial = End { t: stp, f, d: g };
        if !self.stage2 && f <= self.x.f && f > ftest {
            // Stage 1 with a lower value that is not yet a sufficient
            // decrease: step on the modified function ψ.
            let gt = self.gtest;
            let m = |e: End| End { t: e.t, f: e.f - e.t * gt, d: e.d - gt };
            let (mut x, mut y) = (m(self.x), m(self.y));
            let new = cstep(&mut x, &mut y, m(trial), &mut self.bracketed, self.lo, self.hi);
            let u = |e: End| End { t: e.t, f: e.f + e.t * gt, d: e.d + gt };
            (self.x, self.y, self.stp) = (u(x), u(y), new);
        } else {
            self.stp = cstep(&mut self.x, &mut self.y, trial, &mut self.bracketed, self.lo, self.hi);
        }

        if self.bracketed {
            // Bisect when the interval did not shrink enough over two trials.
            if (self.y.t - self.x.t).abs() >= 0.66 * self.width1 {
                self.stp = self.x.t + 0.5 * (self.y.t - self.x.t);
            }
            self.width1 = self.width;
            self.width = (self.y.t - self.x.t).abs();
            self.lo = self.x.t.min(self.y.t);
            self.hi = self.x.t.max(self.y.t);
        } else {
            self.lo = self.stp + XTRAPL * (self.stp - self.x.t);
            self.hi = self.stp + XTRAPU * (self.stp - self.x.t);
        }
        self.stp = self.stp.clamp(self.stp_min, self.stp_max);
        // Without further progress possible, fall back to the best step.
        if self.bracketed
            && (self.stp <= self.lo || self.stp >= self.hi || self.hi - self.lo <= self.tol.xtol * self.hi)
        {
            self.stp = self.x.t;
        }
        Search::Evaluate(self.stp)
    }
}

/// `dcstep`: a safeguarded step from the interval ends `x` (best so far) and
/// `y` and the trial `p`, within `[lo, hi]`; updates the interval.
fn cstep(x: &mut End, y: &mut End, p: End, bracketed: &mut bool, lo: f64, hi: f64) -> f64 {
    let sgnd = p.d * x.d.signum();
    // The minimiser of the cubic through (x.t, x.f, x.d) and (p.t, p.f, p.d)
    // with its discriminant clipped at zero where `clip`.
    let cubic_gamma = |a: End, b: End, clip: bool| {
        let theta = 3.0 * (a.f - b.f) / (b.t - a.t) + a.d + b.d;
        let s = theta.abs().max(a.d.abs()).max(b.d.abs());
        let disc = (theta / s).powi(2) - (a.d / s) * (b.d / s);
        (theta, s * if clip { disc.max(0.0) } else { disc }.sqrt())
    };
    let stpf;
    if p.f > x.f {
        // Case 1: a higher value; the minimiser is bracketed.
        let (theta, mut gamma) = cubic_gamma(*x, p, false);
        if p.t < x.t {
            gamma = -gamma;
        }
        let r = ((gamma - x.d) + theta) / (((gamma - x.d) + gamma) + p.d);
        let stpc = x.t + r * (p.t - x.t);
        let stpq = x.t + ((x.d / ((x.f - p.f) / (p.t - x.t) + x.d)) / 2.0) * (p.t - x.t);
        stpf = if (stpc - x.t).abs() < (stpq - x.t).abs() { stpc } else { stpc + (stpq - stpc) / 2.0 };
        *bracketed = true;
    } else if sgnd < 0.0 {
        // Case 2: lower, derivatives of opposite sign; bracketed.
        let (theta, mut gamma) = cubic_gamma(*x, p, false);
        if p.t > x.t {
            gamma = -gamma;
        }
        let r = ((gamma - p.d) + theta) / (((gamma - p.d) + gamma) + x.d);
        let stpc = p.t + r * (x.t - p.t);
        let stpq = p.t + (p.d / (p.d - x.d)) * (x.t - p.t);
        stpf = if (stpc - p.t).abs() > (stpq - p.t).abs() { stpc } else { stpq };
        *bracketed = true;
    } else if p.d.abs() < x.d.abs() {
        // Case 3: lower, same sign, the derivative decreases in magnitude.
        let (theta, mut gamma) = cubic_gamma(*x, p, true);
        if p.t > x.t {
            gamma = -gamma;
        }
        let r = ((gamma - p.d) + theta) / ((gamma + (x.d - p.d)) + gamma);
        let stpc = if r < 0.0 && gamma != 0.0 {
            p.t + r * (x.t - p.t)
        } else if p.t > x.t {
            hi
        } else {
            lo
        };
        let stpq = p.t + (p.d / (p.d - x.d)) * (x.t - p.t);
        if *bracketed {
            let s = if (stpc - p.t).abs() < (stpq - p.t).abs() { stpc } else { stpq };
            let bound = p.t + 0.66 * (y.t - p.t);
            stpf = if p.t > x.t { s.min(bound) } else { s.max(bound) };
        } else {
            let s = if (stpc - p.t).abs() > (stpq - p.t).abs() { stpc } else { stpq };
            stpf = s.min(hi).max(lo);
        }
    } else {
        // Case 4: lower, same sign, the derivative does not decrease.
        stpf = if *bracketed {
            let (theta, mut gamma) = cubic_gamma(*y, p, false);
            if p.t > y.t {
                gamma = -gamma;
            }
            let r = ((gamma - p.d) + theta) / (((gamma - p.d) + gamma) + y.d);
            p.t + r * (y.t - p.t)
        } else if p.t > x.t {
            hi
        } else {
            lo
        };
    }
    // Update the interval.
    if p.f > x.f {
        *y = p;
    } else {
        if sgnd < 0.0 {
            *y = *x;
        }
        *x = p;
    }
    stpf
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Runs a search on `φ` from step `a0` and returns the final step,
    /// `φ'` there, the evaluation count and how it ended.
    fn run(phi: impl Fn(f64) -> (f64, f64), a0: f64, tol: Tolerances) -> (f64, f64, usize, Search) {
        let (f0, g0) = phi(0.0);
        let mut ls = MoreThuente::new(f0, g0, a0, 0.0, 1e10, tol).unwrap();
        let mut nfev = 0;
        loop {
            let a = ls.step();
            let (f, g) = phi(a);
            nfev += 1;
            match ls.next(f, g) {
                Search::Evaluate(_) => assert!(nfev < 100, "no end"),
                end => return (a, g, nfev, end),
            }
        }
    }

    /// Table 1 of Moré & Thuente (1994): `φ(α) = −α/(α² + β)`, β = 2,
    /// μ = 10⁻³, η = 0.1; evaluations and final step for four first steps.
    #[test]
    fn reproduces_table_1_of_the_paper() {
        let beta = 2.0;
        let phi = |a: f64| (-a / (a * a + beta), (a * a - beta) / (a * a + beta).powi(2));
        // The paper's runs do not stop on the interval's width.
        let tol = Tolerances { ftol: 1e-3, gtol: 0.1, xtol: 1e-10 };
        // (α0, evaluations, α, φ'(α)) as published.
        for (a0, m, a, g) in
            [(1e-3, 6, 1.4, -9.2e-3), (1e-1, 3, 1.4, 4.7e-3), (1e1, 1, 10.0, 9.4e-3), (1e3, 4, 37.0, 7.3e-4)]
        {
            let (a_got, g_got, m_got, end) = run(phi, a0, tol);
            assert_eq!(end, Search::Converged, "α0 = {a0}");
            assert_eq!(m_got, m, "evaluations from α0 = {a0}");
            assert!((a_got - a).abs() <= 0.05 * a, "α from {a0}: {a_got} vs {a}");
            assert!((g_got - g).abs() <= 0.05 * g.abs(), "φ' from {a0}: {g_got} vs {g}");
        }
    }

    /// Table 2: `φ(α) = (α + β)⁵ − 2(α + β)⁴`, β = 0.004, μ = η = 0.1.
    #[test]
    fn reproduces_table_2_of_the_paper() {
        let beta = 0.004;
        let phi = |a: f64| {
            let b: f64 = a + beta;
            (b.powi(5) - 2.0 * b.powi(4), 5.0 * b.powi(4) - 8.0 * b.powi(3))
        };
        let tol = Tolerances { ftol: 0.1, gtol: 0.1, xtol: 1e-10 };
        for (a0, m, a) in [(1e-3, 12, 1.6), (1e-1, 8, 1.6), (1e1, 8, 1.6), (1e3, 11, 1.6)] {
            let (a_got, g_got, m_got, end) = run(phi, a0, tol);
            assert_eq!(end, Search::Converged, "α0 = {a0}");
            assert_eq!(m_got, m, "evaluations from α0 = {a0}");
            assert!((a_got - a).abs() <= 0.05 * a, "α from {a0}: {a_got} vs {a}");
            assert!(g_got.abs() <= 0.1 * phi(0.0).1.abs());
        }
    }

    /// Whatever it ends on satisfies sufficient decrease, on a quadratic
    /// from steps much too short and much too long.
    #[test]
    fn ends_with_sufficient_decrease_on_a_quadratic() {
        let phi = |a: f64| ((a - 3.0).powi(2), 2.0 * (a - 3.0));
        for a0 in [1e-6, 0.1, 1.0, 5.9, 100.0, 1e6] {
            let (a, g, _, end) = run(phi, a0, Tolerances::LBFGSB);
            assert_eq!(end, Search::Converged);
            assert!(phi(a).0 <= 9.0 + 1e-3 * a * -6.0);
            assert!(g.abs() <= 0.9 * 6.0);
        }
    }

    #[test]
    fn refuses_an_ascent_direction_and_a_step_out_of_range() {
        let tol = Tolerances::LBFGSB;
        assert!(MoreThuente::new(0.0, 1.0, 1.0, 0.0, 10.0, tol).is_none());
        assert!(MoreThuente::new(0.0, f64::NAN, 1.0, 0.0, 10.0, tol).is_none());
        assert!(MoreThuente::new(0.0, -1.0, 11.0, 0.0, 10.0, tol).is_none());
    }

    /// At `α_max` with the function still falling, it stops there.
    #[test]
    fn stops_at_the_largest_step() {
        let (f0, g0) = (0.0, -1.0);
        let mut ls = MoreThuente::new(f0, g0, 1.0, 0.0, 1.0, Tolerances::LBFGSB).unwrap();
        assert_eq!(ls.next(-1.0, -1.0), Search::Stopped(Stop::StepMax));
    }
}
