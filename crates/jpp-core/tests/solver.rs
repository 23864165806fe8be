//! The solver on problems with known answers: bounded Rosenbrock,
//! Hock–Schittkowski, a box QP against brute force; and its failure modes.
#![allow(clippy::unwrap_used)]

use jpp_core::Error;
use jpp_core::solver::test_problems::{bounded_rosenbrock, hock_schittkowski};
use jpp_core::solver::{
    BoxOptions, BoxStatus, FnConstraint, FnCost, LineSearch, Problem, SolverOptions, Status, minimize_box,
    random_starts, solve, solve_multistart,
};
use proptest::prelude::*;

const INF: f64 = f64::INFINITY;

/// Central differences of a vector function.
fn central_difference(n: usize, m: usize, x: &[f64], mut f: impl FnMut(&[f64], &mut [f64])) -> Vec<f64> {
    let h = 1e-6;
    let mut jac = vec![0.0; m * n];
    let (mut fp, mut fm) = (vec![0.0; m], vec![0.0; m]);
    for j in 0..n {
        let mut xp = x.to_vec();
        let mut xm = x.to_vec();
        xp[j] += h;
        xm[j] -= h;
        f(&xp, &mut fp);
        f(&xm, &mut fm);
        for i in 0..m {
            jac[i * n + j] = (fp[i] - fm[i]) / (2.0 * h);
        }
    }
    jac
}

#[test]
fn test_problem_derivatives_match_central_differences() {
    let rosenbrock = [2, 10].map(|n| bounded_rosenbrock(n).0);
    for hs in hock_schittkowski().into_iter().chain(rosenbrock) {
        let x: Vec<f64> = hs.x0.iter().enumerate().map(|(i, v)| v + 0.37 * (i as f64 + 1.0)).collect();
        let mut g = vec![0.0; hs.n];
        (hs.f)(&x, &mut g);
        let fd = central_difference(hs.n, 1, &x, |x, out| out[0] = (hs.f)(x, &mut vec![0.0; x.len()]));
        for (a, b) in g.iter().zip(&fd) {
            assert!((a - b).abs() < 1e-5 * (1.0 + b.abs()), "{} gradient: {a} vs {b}", hs.name);
        }
        for (c, m, _, _) in &hs.cons {
            let (mut v, mut jac) = (vec![0.0; *m], vec![0.0; m * hs.n]);
            c(&x, &mut v, &mut jac);
            let fd = central_difference(hs.n, *m, &x, |x, out| c(x, out, &mut vec![0.0; m * x.len()]));
            for (a, b) in jac.iter().zip(&fd) {
                assert!((a - b).abs() < 1e-5 * (1.0 + b.abs()), "{} Jacobian: {a} vs {b}", hs.name);
            }
        }
    }
}

#[test]
fn hock_schittkowski_problems_reach_their_published_optima() {
    // The default inner solver (L-BFGS-B's) and the planner's.
    let planner_like = SolverOptions {
        inner_line_search: LineSearch::Backtracking,
        inner_memory: usize::MAX,
        ..SolverOptions::default()
    };
    for (opts, hs) in [SolverOptions::default(), planner_like]
        .into_iter()
        .flat_map(|o| hock_schittkowski().into_iter().map(move |hs| (o, hs)))
    {
        let r = solve(&hs.problem(), &hs.x0, &opts).unwrap();
        let rel = (r.objective - hs.f_star).abs() / hs.f_star.abs().max(1.0);
        println!(
            "{} ({:?}): {:?} f = {:.10} (published {:.10}), violation {:.1e}, {} evaluations, {} outer",
            hs.name,
            opts.inner_line_search,
            r.status,
            r.objective,
            hs.f_star,
            r.max_violation,
            r.evaluations,
            r.outer_iterations
        );
        assert_eq!(r.status, Status::Converged, "{}", hs.name);
        assert!(rel < 1e-6, "{}: f = {} vs {}", hs.name, r.objective, hs.f_star);
        assert!(r.max_violation < 1e-6, "{}: violation {}", hs.name, r.max_violation);
        for (i, x) in r.x.iter().enumerate() {
            assert!(*x >= hs.lower[i] && *x <= hs.upper[i], "{} leaves its bounds", hs.name);
        }
    }
}

#[test]
fn a_passed_deadline_stops_after_the_first_outer_iteration() {
    let mut cut_short = 0;
    for hs in hock_schittkowski() {
        let free = solve(&hs.problem(), &hs.x0, &SolverOptions::default()).unwrap();
        if free.outer_iterations < 2 {
            continue; // solved in one: nothing for a deadline to cut
        }
        let opts = SolverOptions { deadline: Some(std::time::Instant::now()), ..SolverOptions::default() };
        let cut = solve(&hs.problem(), &hs.x0, &opts).unwrap();
        assert_eq!(cut.status, Status::DeadlinePassed, "{}", hs.name);
        assert_eq!(cut.outer_iterations, 1, "{}", hs.name);
        assert!(cut.evaluations < free.evaluations, "{}", hs.name);
        // A deadline far away changes nothing.
        let far =
            SolverOptions { deadline: Some(std::time::Instant::now() + std::time::Duration::from_secs(3600)), ..opts };
        let same = solve(&hs.problem(), &hs.x0, &far).unwrap();
        assert_eq!((same.status, same.x, same.evaluations), (free.status, free.x, free.evaluations), "{}", hs.name);
        cut_short += 1;
    }
    assert!(cut_short >= 3, "only {cut_short} problems need more than one outer iteration");
}

#[test]
fn bounded_rosenbrock_converges_to_the_constrained_minimum() {
    for n in [2, 10, 30] {
        let (tp, x_star) = bounded_rosenbrock(n);
        let (p, f_star) = (tp.problem(), tp.f_star);
        let r = solve(&p, &tp.x0, &SolverOptions::default()).unwrap();
        println!(
            "rosenbrock n={n}: {:?}, f = {:.3e} vs {:.3e}, {} evaluations",
            r.status, r.objective, f_star, r.evaluations
        );
        assert_eq!(r.status, Status::Converged);
        assert!((r.objective - f_star).abs() < 1e-8 * f_star.max(1.0), "n={n}: {} vs {}", r.objective, f_star);
        for (a, b) in r.x.iter().zip(&x_star) {
            assert!((a - b).abs() < 1e-5, "n={n}: x = {:?}", r.x);
        }
        // The caps below 1 are active.
        assert!(r.x.iter().zip(p.upper()).filter(|(x, u)| *x == *u && **u < 1.0).count() >= n / 3);
    }
}

/// The minimum of `½xᵀQx − bᵀx` over a box by enumerating which variables
/// sit at which bound (3ⁿ cases) and solving each reduced system.
fn box_qp_brute_force(q: &nalgebra::DMatrix<f64>, b: &[f64], lo: &[f64], hi: &[f64]) -> (Vec<f64>, f64) {
    let n = b.len();
    let mut best = (vec![], f64::INFINITY);
    for code in 0..3usize.pow(n as u32) {
        let state: Vec<usize> = (0..n).map(|i| (code / 3usize.pow(i as u32)) % 3).collect();
        let mut x: Vec<f64> = (0..n).map(|i| [lo[i], hi[i], 0.0][state[i]]).collect();
        let free: Vec<usize> = (0..n).filter(|&i| state[i] == 2).collect();
        if !free.is_empty() {
            let qff = nalgebra::DMatrix::from_fn(free.len(), free.len(), |r, c| q[(free[r], free[c])]);
            let rhs = nalgebra::DVector::from_fn(free.len(), |r, _| {
                b[free[r]] - (0..n).filter(|&j| state[j] != 2).map(|j| q[(free[r], j)] * x[j]).sum::<f64>()
            });
            let Some(sol) = qff.lu().solve(&rhs) else { continue };
            for (k, &i) in free.iter().enumerate() {
                x[i] = sol[k];
            }
        }
        if (0..n).any(|i| x[i] < lo[i] - 1e-12 || x[i] > hi[i] + 1e-12) {
            continue;
        }
        let xv = nalgebra::DVector::from_vec(x.clone());
        let f = 0.5 * xv.dot(&(q * &xv)) - b.iter().zip(&x).map(|(a, c)| a * c).sum::<f64>();
        if f < best.1 {
            best = (x, f);
        }
    }
    best
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(40))]

    #[test]
    fn box_qp_matches_brute_force_over_active_sets(
        a in prop::collection::vec(-1.0f64..1.0, 25),
        b in prop::collection::vec(-3.0f64..3.0, 5),
        lo in prop::collection::vec(-1.0f64..0.0, 5),
        width in prop::collection::vec(0.1f64..1.5, 5),
    ) {
        let n = 5;
        let am = nalgebra::DMatrix::from_row_slice(n, n, &a);
        let q = am.transpose() * &am + nalgebra::DMatrix::identity(n, n) * 0.2;
        let hi: Vec<f64> = lo.iter().zip(&width).map(|(l, w)| l + w).collect();
        let (x_ref, f_ref) = box_qp_brute_force(&q, &b, &lo, &hi);
        // Limited memory of one pair and of L-BFGS-B's ten, and full BFGS;
        // both line searches.
        for (memory, line_search) in [1, 10, usize::MAX].into_iter().flat_map(|m| [(m, LineSearch::MoreThuente), (m, LineSearch::Backtracking)]) {
            let (qc, bc) = (q.clone(), b.clone());
            let r = minimize_box(
                move |x, g| {
                    let xv = nalgebra::DVector::from_column_slice(x);
                    let qx = &qc * &xv;
                    for i in 0..x.len() { g[i] = qx[i] - bc[i]; }
                    0.5 * xv.dot(&qx) - bc.iter().zip(x).map(|(a, c)| a * c).sum::<f64>()
                },
                &vec![0.0; n], &lo, &hi, &BoxOptions { gtol: 1e-10, memory, line_search, ..BoxOptions::default() },
            );
            prop_assert!(r.status.converged(), "memory {}: {:?}", memory, r.status);
            prop_assert!((r.f - f_ref).abs() < 1e-9 * (1.0 + f_ref.abs()), "memory {}: {} vs {}", memory, r.f, f_ref);
            for (x, y) in r.x.iter().zip(&x_ref) {
                prop_assert!((x - y).abs() < 1e-6, "memory {}: {:?} vs {:?}", memory, r.x, x_ref);
            }
        }
    }
}

#[test]
fn an_infeasible_problem_ends_infeasible_naming_the_constraint() {
    // x0 + x1 >= 3 cannot hold in the unit box.
    let mut p = Problem::new(2);
    p.set_bounds(&[0.0, 0.0], &[1.0, 1.0]).unwrap();
    p.add_cost(
        "norm",
        FnCost::new(2, |x, g| {
            g.copy_from_slice(&[2.0 * x[0], 2.0 * x[1]]);
            x[0] * x[0] + x[1] * x[1]
        }),
        &[0, 1],
    )
    .unwrap();
    p.add_constraint(
        "reach",
        FnConstraint::new(2, 1, |x, c, j| {
            c[0] = x[0] + x[1];
            j.copy_from_slice(&[1.0, 1.0]);
        }),
        &[0, 1],
        &[3.0],
        &[INF],
    )
    .unwrap();
    let r = solve(&p, &[0.5, 0.5], &SolverOptions::default()).unwrap();
    match &r.status {
        Status::Infeasible { violated } => {
            assert_eq!(violated.len(), 1);
            assert_eq!((violated[0].name.as_str(), violated[0].index), ("reach", 0));
            assert!((violated[0].amount - 1.0).abs() < 1e-6, "{}", violated[0].amount);
        }
        other => panic!("expected Infeasible, got {other:?}"),
    }
    // Bounded: the penalty grows tenfold per outer iteration up to its cap.
    assert!(r.outer_iterations <= 30, "{} outer iterations", r.outer_iterations);
    assert_eq!(r.x, vec![1.0, 1.0]);
}

#[test]
fn nan_costs_end_in_a_numerical_error() {
    // NaN at the start.
    let mut p = Problem::new(1);
    p.add_cost(
        "sqrt",
        FnCost::new(1, |x, g| {
            g[0] = 0.5 / x[0].sqrt();
            x[0].sqrt()
        }),
        &[0],
    )
    .unwrap();
    let r = solve(&p, &[-1.0], &SolverOptions::default()).unwrap();
    assert_eq!(r.status, Status::NumericalError);
    // NaN everywhere but the start: the line search finds nothing finite.
    let mut p = Problem::new(1);
    p.add_cost(
        "spike",
        FnCost::new(1, |x, g| {
            g[0] = 1.0;
            if x[0] == 0.0 { 0.0 } else { f64::NAN }
        }),
        &[0],
    )
    .unwrap();
    let r = solve(&p, &[0.0], &SolverOptions::default()).unwrap();
    assert_eq!(r.status, Status::NumericalError);
    // A constraint that returns NaN is caught the same way.
    let mut p = Problem::new(1);
    p.add_cost(
        "sq",
        FnCost::new(1, |x, g| {
            g[0] = 2.0 * x[0];
            x[0] * x[0]
        }),
        &[0],
    )
    .unwrap();
    p.add_constraint(
        "nan",
        FnConstraint::new(1, 1, |_, c, j| {
            c[0] = f64::NAN;
            j[0] = 0.0;
        }),
        &[0],
        &[0.0],
        &[1.0],
    )
    .unwrap();
    assert_eq!(solve(&p, &[0.3], &SolverOptions::default()).unwrap().status, Status::NumericalError);
}

#[test]
fn a_bound_only_problem_stops_on_each_criterion() {
    let quad = |x: &[f64], g: &mut [f64]| {
        g[0] = 2.0 * (x[0] - 3.0);
        (x[0] - 3.0).powi(2)
    };
    let r = minimize_box(quad, &[0.0], &[-1.0], &[1.0], &BoxOptions::default());
    assert_eq!((r.status, r.x[0]), (BoxStatus::ProjectedGradient, 1.0));
    let r = minimize_box(quad, &[0.0], &[-5.0], &[5.0], &BoxOptions { max_iterations: 0, ..BoxOptions::default() });
    assert_eq!(r.status, BoxStatus::IterationLimit);
    // x⁴ converges slowly (its Hessian vanishes at 0): the relative decrease falls below ftol first.
    let quartic = |x: &[f64], g: &mut [f64]| {
        g[0] = 4.0 * x[0].powi(3);
        x[0].powi(4)
    };
    let r =
        minimize_box(quartic, &[0.7], &[-5.0], &[5.0], &BoxOptions { gtol: 0.0, ftol: 1e-6, ..BoxOptions::default() });
    println!("quartic: {:?} x = {:?} after {} iterations", r.status, r.x, r.iterations);
    assert_eq!(r.status, BoxStatus::RelativeChange);
    assert!(r.x[0].abs() < 0.1 && r.projected_gradient > 0.0);
}

#[test]
fn misuse_is_an_error() {
    let mut p = Problem::new(2);
    assert!(matches!(p.set_bounds(&[0.0, 2.0], &[1.0, 1.0]), Err(Error::InvalidBounds { index: 1, .. })));
    assert!(matches!(p.set_bounds(&[0.0], &[1.0]), Err(Error::SizeMismatch { .. })));
    assert!(matches!(p.add_cost("c", FnCost::new(1, |_, _| 0.0), &[2]), Err(Error::NoSuchVariable { index: 2, .. })));
    assert!(matches!(p.add_cost("c", FnCost::new(2, |_, _| 0.0), &[0]), Err(Error::SizeMismatch { .. })));
    let c = || FnConstraint::new(2, 1, |_, c, _| c[0] = 0.0);
    assert!(matches!(p.add_constraint("c", c(), &[0, 1], &[1.0], &[0.0]), Err(Error::InvalidBounds { .. })));
    // Bounds no number meets: an equality at +∞ or −∞.
    let inf = f64::INFINITY;
    for (l, u) in [(inf, inf), (-inf, -inf)] {
        let e = p.add_constraint("c", c(), &[0, 1], &[l], &[u]);
        assert!(matches!(e, Err(Error::InvalidBounds { .. })), "[{l}, {u}]: {e:?}");
    }
    assert!(matches!(p.set_bounds(&[0.0, inf], &[1.0, inf]), Err(Error::InvalidBounds { index: 1, .. })));
    // A constraint id of another, larger problem: an error, not a panic.
    let mut other = Problem::new(2);
    other.add_constraint("a", c(), &[0, 1], &[0.0], &[0.0]).unwrap();
    let second = other.add_constraint("b", c(), &[0, 1], &[0.0], &[0.0]).unwrap();
    let mut one = Problem::new(2);
    one.add_constraint("a", c(), &[0, 1], &[0.0], &[0.0]).unwrap();
    let e = one.set_constraint_bounds(second, &[0.0], &[1.0]).unwrap_err();
    assert!(e.to_string().contains("not one of this problem's 1 constraints"), "{e}");
    assert!(matches!(solve(&p, &[0.0], &SolverOptions::default()), Err(Error::SizeMismatch { .. })));
    let bad = SolverOptions { penalty_growth: 1.0, ..SolverOptions::default() };
    assert!(matches!(solve(&p, &[0.0, 0.0], &bad), Err(Error::InvalidOption { .. })));
}

#[test]
fn multistart_is_deterministic_and_returns_the_best_feasible_start() {
    // Two local minima of a double well (no constraint): the global one at x0 ≈ −1.
    let mut p = Problem::new(2);
    p.set_bounds(&[-2.0, -2.0], &[2.0, 2.0]).unwrap();
    p.add_cost(
        "well",
        FnCost::new(2, |x, g| {
            g[0] = 4.0 * x[0] * (x[0] * x[0] - 1.0) + 0.3;
            g[1] = 2.0 * x[1];
            (x[0] * x[0] - 1.0).powi(2) + 0.3 * x[0] + x[1] * x[1]
        }),
        &[0, 1],
    )
    .unwrap();
    let starts = random_starts(&p, 12, 7, &[0.0, 0.0], 1.0).unwrap();
    assert_eq!(starts, random_starts(&p, 12, 7, &[0.0, 0.0], 1.0).unwrap());
    assert_ne!(starts, random_starts(&p, 12, 8, &[0.0, 0.0], 1.0).unwrap());
    let opts = SolverOptions::default();
    let one = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
    let serial = one.install(|| solve_multistart(&p, &starts, &opts)).unwrap();
    let parallel = solve_multistart(&p, &starts, &opts).unwrap();
    assert_eq!(serial.best, parallel.best);
    for (a, b) in serial.results.iter().zip(&parallel.results) {
        assert_eq!(a.x, b.x);
    }
    let best = parallel.best().unwrap();
    assert!(best.x[0] < -0.9, "best {:?}", best.x);
    for r in &parallel.results {
        assert!(r.objective >= best.objective - 1e-12);
    }
    // Starts on both sides of the hump found both minima.
    assert!(parallel.results.iter().any(|r| r.x[0] > 0.9));
}

#[test]
fn bounds_too_wide_to_sample_and_a_start_outside_them_are_handled() {
    // Uniform starts in [−1e308, 1e308]: the width overflows, an error (rand panicked).
    let mut p = Problem::new(1);
    p.set_bounds(&[-1e308], &[1e308]).unwrap();
    p.add_cost(
        "x²",
        FnCost::new(1, |x, g| {
            g[0] = 2.0 * x[0];
            x[0] * x[0]
        }),
        &[0],
    )
    .unwrap();
    let e = random_starts(&p, 3, 1, &[0.0], 1.0).unwrap_err();
    assert!(e.to_string().contains("too wide to sample"), "{e}");
    // One infinite bound: drawn about the centre, where a spread of f64::MAX overflows too.
    p.set_bounds(&[0.0], &[INF]).unwrap();
    assert_eq!(random_starts(&p, 3, 1, &[0.0], 1.0).unwrap().len(), 3);
    let e = random_starts(&p, 3, 1, &[0.0], f64::MAX).unwrap_err();
    assert!(e.to_string().contains("too wide to sample"), "{e}");
    // No outer iteration at all returns the start, moved into the bounds.
    p.set_bounds(&[-1.0], &[1.0]).unwrap();
    let r = solve(&p, &[5.0], &SolverOptions { max_outer: 0, ..SolverOptions::default() }).unwrap();
    assert_eq!(r.x, [1.0]);
}
