//! Runs the solver on its standard test problems and prints one JSON object
//! per line: evaluations, iterations, status, objective, and the median
//! wall time over repeated solves. `scripts/bench_solver.py` compares these
//! with scipy on the same problems.
//!
//! `cargo run --release -p jpp-core --example solver_report`

use std::time::Instant;

use jpp_core::solver::test_problems::{TestProblem, bounded_rosenbrock, hock_schittkowski};
use jpp_core::solver::{SolverOptions, solve};

fn main() {
    let mut problems: Vec<TestProblem> = [2, 10, 30].map(|n| bounded_rosenbrock(n).0).into();
    problems.extend(hock_schittkowski());
    let opts = SolverOptions::default();
    for tp in &problems {
        let p = tp.problem();
        let Ok(r) = solve(&p, &tp.x0, &opts) else {
            eprintln!("{}: misuse", tp.name);
            continue;
        };
        // Median wall time over enough repeats to last ~0.2 s.
        let reps = (0.2 / r.time.as_secs_f64().max(1e-6)).clamp(5.0, 5000.0) as usize;
        let times: Vec<f64> = (0..reps)
            .map(|_| {
                let t = Instant::now();
                let _ = std::hint::black_box(solve(&p, &tp.x0, &opts));
                t.elapsed().as_secs_f64() * 1e6
            })
            .collect();

        println!(
            "{{\"problem\": \"{}\", \"solver\": \"jpp\", \"status\": \"{:?}\", \"objective\": {:.12e}, \"f_star\": {:.12e}, \"max_violation\": {:.3e}, \"evaluations\": {}, \"iterations\": {}, \"median_us\": {:.2}}}",
            tp.name,
            r.status,
            r.objective,
            tp.f_star,
            r.max_violation,
            r.evaluations,
            r.inner_iterations,
            jpp_core::stats::median(&times)
        );
    }
}
