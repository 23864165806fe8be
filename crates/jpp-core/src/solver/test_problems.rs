//! Standard test problems with published or closed-form optima, for the
//! solver's tests, examples and benchmarks: Hock–Schittkowski problems 6,
//! 7, 21, 35, 71 and 76, and a bounded extended Rosenbrock function.
//!
//! Each is plain functions, so that its derivatives can be checked against
//! finite differences and the same problem run through other solvers.

use super::{FnConstraint, FnCost, Problem};

/// A cost as a function `|x, grad| -> f`.
pub type CostFn = fn(&[f64], &mut [f64]) -> f64;
/// A constraint as a function `|x, values, jacobian|` (row-major Jacobian).
pub type ConFn = fn(&[f64], &mut [f64], &mut [f64]);

/// A constraint of a [`TestProblem`]: function, outputs, lower, upper bounds.
pub type TestConstraint = (ConFn, usize, Vec<f64>, Vec<f64>);

/// A problem with a known optimum.
pub struct TestProblem {
    /// Name, as in the literature.
    pub name: &'static str,
    /// Number of variables.
    pub n: usize,
    /// The objective.
    pub f: CostFn,
    /// The constraints.
    pub cons: Vec<TestConstraint>,
    /// Variable lower bounds.
    pub lower: Vec<f64>,
    /// Variable upper bounds.
    pub upper: Vec<f64>,
    /// The standard starting point.
    pub x0: Vec<f64>,
    /// The published optimal value.
    pub f_star: f64,
}

impl TestProblem {
    /// As a [`Problem`]: one cost `f`, constraints `c1, c2, …`.
    pub fn problem(&self) -> Problem {
        let mut p = Problem::new(self.n);
        let vars: Vec<usize> = (0..self.n).collect();
        // The definitions below are consistent, so these cannot fail.
        let _ = p.set_bounds(&self.lower, &self.upper);
        let _ = p.add_cost("f", FnCost::new(self.n, self.f), &vars);
        for (k, (c, m, lo, hi)) in self.cons.iter().enumerate() {
            let _ = p.add_constraint(&format!("c{}", k + 1), FnConstraint::new(self.n, *m, *c), &vars, lo, hi);
        }
        p
    }
}

const INF: f64 = f64::INFINITY;

/// Hock & Schittkowski, "Test Examples for Nonlinear Programming Codes" (1981).
pub fn hock_schittkowski() -> Vec<TestProblem> {
    vec![
        TestProblem {
            name: "HS6",
            n: 2,
            f: |x, g| {
                g[0] = -2.0 * (1.0 - x[0]);
                g[1] = 0.0;
                (1.0 - x[0]).powi(2)
            },
            cons: vec![(
                |x, c, j| {
                    c[0] = 10.0 * (x[1] - x[0] * x[0]);
                    j.copy_from_slice(&[-20.0 * x[0], 10.0]);
                },
                1,
                vec![0.0],
                vec![0.0],
            )],
            lower: vec![-INF; 2],
            upper: vec![INF; 2],
            x0: vec![-1.2, 1.0],
            f_star: 0.0,
        },
        TestProblem {
            name: "HS7",
            n: 2,
            f: |x, g| {
                g[0] = 2.0 * x[0] / (1.0 + x[0] * x[0]);
                g[1] = -1.0;
                (1.0 + x[0] * x[0]).ln() - x[1]
            },
            cons: vec![(
                |x, c, j| {
                    let a = 1.0 + x[0] * x[0];
                    c[0] = a * a + x[1] * x[1] - 4.0;
                    j.copy_from_slice(&[4.0 * x[0] * a, 2.0 * x[1]]);
                },
                1,
                vec![0.0],
                vec![0.0],
            )],
            lower: vec![-INF; 2],
            upper: vec![INF; 2],
            x0: vec![2.0, 2.0],
            f_star: -(3f64.sqrt()),
        },
        TestProblem {
            name: "HS21",
            n: 2,
            f: |x, g| {
                g[0] = 0.02 * x[0];
                g[1] = 2.0 * x[1];
                0.01 * x[0] * x[0] + x[1] * x[1] - 100.0
            },
            cons: vec![(
                |x, c, j| {
                    c[0] = 10.0 * x[0] - x[1] - 10.0;
                    j.copy_from_slice(&[10.0, -1.0]);
                },
                1,
                vec![0.0],
                vec![INF],
            )],
            lower: vec![2.0, -50.0],
            upper: vec![50.0, 50.0],
            x0: vec![-1.0, -1.0],
            f_star: -99.96,
        },
        TestProblem {
            name: "HS35",
            n: 3,
            f: |x, g| {
                g[0] = -8.0 + 4.0 * x[0] + 2.0 * x[1] + 2.0 * x[2];
                g[1] = -6.0 + 4.0 * x[1] + 2.0 * x[0];
                g[2] = -4.0 + 2.0 * x[2] + 2.0 * x[0];
                9.0 - 8.0 * x[0] - 6.0 * x[1] - 4.0 * x[2]
                    + 2.0 * x[0] * x[0]
                    + 2.0 * x[1] * x[1]
                    + x[2] * x[2]
                    + 2.0 * x[0] * x[1]
                    + 2.0 * x[0] * x[2]
            },
            cons: vec![(
                |x, c, j| {
                    c[0] = 3.0 - x[0] - x[1] - 2.0 * x[2];
                    j.copy_from_slice(&[-1.0, -1.0, -2.0]);
                },
                1,
                vec![0.0],
                vec![INF],
            )],
            lower: vec![0.0; 3],
            upper: vec![INF; 3],
            x0: vec![0.5; 3],
            f_star: 1.0 / 9.0,
        },
        TestProblem {
            name: "HS71",
            n: 4,
            f: |x, g| {
                let s = x[0] + x[1] + x[2];
                g[0] = x[3] * (2.0 * x[0] + x[1] + x[2]);
                g[1] = x[0] * x[3];
                g[2] = x[0] * x[3] + 1.0;
                g[3] = x[0] * s;
                x[0] * x[3] * s + x[2]
            },
            cons: vec![
                (
                    |x, c, j| {
                        c[0] = x[0] * x[1] * x[2] * x[3] - 25.0;
                        j.copy_from_slice(&[
                            x[1] * x[2] * x[3],
                            x[0] * x[2] * x[3],
                            x[0] * x[1] * x[3],
                            x[0] * x[1] * x[2],
                        ]);
                    },
                    1,
                    vec![0.0],
                    vec![INF],
                ),
                (
                    |x, c, j| {
                        c[0] = x.iter().map(|v| v * v).sum::<f64>() - 40.0;
                        j.copy_from_slice(&[2.0 * x[0], 2.0 * x[1], 2.0 * x[2], 2.0 * x[3]]);
                    },
                    1,
                    vec![0.0],
                    vec![0.0],
                ),
            ],
            lower: vec![1.0; 4],
            upper: vec![5.0; 4],
            x0: vec![1.0, 5.0, 5.0, 1.0],
            f_star: 17.014_017_3,
        },
        TestProblem {
            name: "HS76",
            n: 4,
            f: |x, g| {
                g[0] = 2.0 * x[0] - x[2] - 1.0;
                g[1] = x[1] - 3.0;
                g[2] = 2.0 * x[2] - x[0] + x[3] + 1.0;
                g[3] = x[3] + x[2] - 1.0;
                x[0] * x[0] + 0.5 * x[1] * x[1] + x[2] * x[2] + 0.5 * x[3] * x[3] - x[0] * x[2] + x[2] * x[3]
                    - x[0]
                    - 3.0 * x[1]
                    + x[2]
                    - x[3]
            },
            cons: vec![(
                |x, c, j| {
                    c[0] = 5.0 - x[0] - 2.0 * x[1] - x[2] - x[3];
                    c[1] = 4.0 - 3.0 * x[0] - x[1] - 2.0 * x[2] + x[3];
                    c[2] = x[1] + 4.0 * x[2] - 1.5;
                    j.copy_from_slice(&[-1.0, -2.0, -1.0, -1.0, -3.0, -1.0, -2.0, 1.0, 0.0, 1.0, 4.0, 0.0]);
                },
                3,
                vec![0.0; 3],
                vec![INF; 3],
            )],
            lower: vec![0.0; 4],
            upper: vec![INF; 4],
            x0: vec![0.5; 4],
            f_star: -103.0 / 22.0, // -4.681818…
        },
    ]
}

/// Extended Rosenbrock (Moré, Garbow & Hillstrom 1981, #21) in `n` (even)
/// variables: independent pairs `100(x₂ₖ₊₁ − x₂ₖ²)² + (1 − x₂ₖ)²`, with caps
/// `x₂ₖ ≤ aₖ` (aₖ between 0.3 and 0.7 on two pairs in three, 2 on the third)
/// and all variables in [−2, 2]. A pair capped at `a < 1` has its
/// constrained minimum at `(a, a²)` with value `(1 − a)²`; an uncapped one
/// at `(1, 1)`. Returns the problem and the known minimiser.
pub fn bounded_rosenbrock(n: usize) -> (TestProblem, Vec<f64>) {
    let pairs = n / 2;
    let mut lower = vec![-2.0; n];
    let mut upper = vec![2.0; n];
    let mut x_star = vec![0.0; n];
    let mut f_star = 0.0;
    for k in 0..pairs {
        let a: f64 = if k % 3 == 2 { 2.0 } else { 0.3 + 0.1 * (k % 5) as f64 };
        upper[2 * k] = a;
        lower[2 * k + 1] = -2.0;
        let xa = a.min(1.0);
        x_star[2 * k] = xa;
        x_star[2 * k + 1] = xa * xa;
        f_star += (1.0 - xa).powi(2);
    }
    let x0 = (0..n).map(|i| if i % 2 == 0 { -1.2 } else { 1.0 }).collect();
    let f: CostFn = |x, g| {
        let mut f = 0.0;
        for k in 0..x.len() / 2 {
            let (a, b) = (x[2 * k], x[2 * k + 1]);
            f += 100.0 * (b - a * a).powi(2) + (1.0 - a).powi(2);
            g[2 * k] = -400.0 * a * (b - a * a) - 2.0 * (1.0 - a);
            g[2 * k + 1] = 200.0 * (b - a * a);
        }
        f
    };
    let name = match n {
        2 => "Rosenbrock-2",
        10 => "Rosenbrock-10",
        30 => "Rosenbrock-30",
        _ => "Rosenbrock",
    };
    (TestProblem { name, n, f, cons: vec![], lower, upper, x0, f_star }, x_star)
}
