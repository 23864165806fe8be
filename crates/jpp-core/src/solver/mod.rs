//! A generic constrained optimiser: augmented Lagrangian around projected
//! BFGS, from many starts. It knows nothing of robots.
//!
//! ```text
//! minimise   Σ costs(x)
//! subject to lower ≤ x ≤ upper                (kept by the inner solver)
//!            l_c ≤ c(x) ≤ u_c  for each constraint c   (augmented Lagrangian)
//! ```
//!
//! - [`Problem`]: variables with box bounds, [`Cost`]s and [`Constraint`]s
//!   bound to subsets of them.
//! - [`minimize_box`]: projected quasi-Newton as L-BFGS-B (generalized
//!   Cauchy point, subspace step, Moré–Thuente line search) for the
//!   box-constrained subproblems (usable alone for bound-only problems).
//! - [`solve`]: the augmented Lagrangian outer loop; [`SolveResult`] says
//!   how it ended ([`Status`]), with multipliers, violation, counts, time.
//! - [`solve_multistart`], [`random_starts`]: many starts in parallel.
//!
//! ```
//! use jpp_core::solver::{FnConstraint, FnCost, Problem, SolverOptions, solve};
//!
//! // min (x0 − 2)² + (x1 − 1)²  s.t.  x0 + x1 ≤ 2,  0 ≤ x ≤ 10
//! let mut p = Problem::new(2);
//! p.set_bounds(&[0.0, 0.0], &[10.0, 10.0])?;
//! p.add_cost("distance", FnCost::new(2, |x, g| {
//!     g[0] = 2.0 * (x[0] - 2.0);
//!     g[1] = 2.0 * (x[1] - 1.0);
//!     (x[0] - 2.0).powi(2) + (x[1] - 1.0).powi(2)
//! }), &[0, 1])?;
//! p.add_constraint("budget", FnConstraint::new(2, 1, |x, c, j| {
//!     c[0] = x[0] + x[1];
//!     j.copy_from_slice(&[1.0, 1.0]);
//! }), &[0, 1], &[f64::NEG_INFINITY], &[2.0])?;
//! let r = solve(&p, &[0.0, 0.0], &SolverOptions::default())?;
//! assert!(r.converged());
//! assert!((r.x[0] - 1.5).abs() < 1e-6 && (r.x[1] - 0.5).abs() < 1e-6);
//! assert!((r.multipliers[0] + 1.0).abs() < 1e-5); // upper side active: y < 0
//! # Ok::<(), jpp_core::Error>(())
//! ```

mod augmented_lagrangian;
mod line_search;
mod multistart;
mod problem;
mod projected_bfgs;
pub mod test_problems;

pub use augmented_lagrangian::{SolveResult, SolverOptions, Status, TraceRow, Violation, solve};
pub use multistart::{MultiStartResult, random_starts, solve_multistart};
pub use problem::{Constraint, ConstraintId, Cost, FnConstraint, FnCost, Problem};
pub use projected_bfgs::{BoxOptions, BoxResult, BoxStatus, LineSearch, minimize_box, projected_gradient_norm};
