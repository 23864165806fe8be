//! Many starts, solved in parallel; the best feasible one wins.

use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};
use rayon::prelude::*;

use super::augmented_lagrangian::{SolveResult, SolverOptions, solve};
use super::problem::Problem;
use crate::{Error, Result};

/// Every start's result, and which one is best.
#[derive(Clone, Debug)]
pub struct MultiStartResult {
    /// Index into `results` of the converged result with the lowest
    /// objective (the lowest index on ties); `None` if none converged.
    pub best: Option<usize>,
    /// One result per start, in the order of the starts.
    pub results: Vec<SolveResult>,
}

impl MultiStartResult {
    /// The best result, if any start converged.
    pub fn best(&self) -> Option<&SolveResult> {
        self.best.map(|i| &self.results[i])
    }
}

/// Solves from every start in parallel (rayon). The outcome does not
/// depend on the number of threads.
pub fn solve_multistart(problem: &Problem, starts: &[Vec<f64>], opts: &SolverOptions) -> Result<MultiStartResult> {
    let results = starts.par_iter().map(|x0| solve(problem, x0, opts)).collect::<Result<Vec<_>>>()?;
    let best = results
        .iter()
        .enumerate()
        .filter(|(_, r)| r.converged())
        .min_by(|(i, a), (j, b)| a.objective.total_cmp(&b.objective).then(i.cmp(j)))
        .map(|(i, _)| i);
    Ok(MultiStartResult { best, results })
}

/// `count` starts drawn uniformly in the variable bounds, deterministic for
/// `seed`. A variable with an infinite bound is drawn within `± spread` of
/// `center` instead (and clamped to its bounds).
pub fn random_starts(problem: &Problem, count: usize, seed: u64, center: &[f64], spread: f64) -> Result<Vec<Vec<f64>>> {
    if center.len() != problem.num_vars() {
        return Err(Error::SizeMismatch { what: "center".into(), expected: problem.num_vars(), got: center.len() });
    }
    let (lo, hi) = (problem.lower(), problem.upper());
    // Where each variable is drawn: its bounds, or ± spread about the
    // centre where a bound is infinite.
    let ranges: Vec<(f64, f64)> = (0..lo.len())
        .map(|i| {
            if lo[i].is_finite() && hi[i].is_finite() {
                (lo[i], hi[i])
            } else {
                (center[i] - spread, center[i] + spread)
            }
        })
        .collect();
    // Uniform sampling needs a finite width: bounds of ±1e308 overflow it,
    // as do an infinite or NaN spread or centre where they are used.
    if let Some((i, (a, b))) = ranges.iter().enumerate().find(|(_, (a, b))| !(b - a).is_finite()) {
        return Err(Error::InvalidInput(format!(
            "random starts: variable {i} would be drawn in [{a}, {b}], too wide to sample uniformly"
        )));
    }
    Ok((0..count as u64)
        .map(|k| {
            // One stream per start, so starts do not depend on each other.
            let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed ^ k.wrapping_mul(0x9e37_79b9_7f4a_7c15));
            ranges
                .iter()
                .enumerate()
                .map(|(i, &(a, b))| {
                    let v: f64 = if b > a { rng.random_range(a..b) } else { a };
                    v.clamp(lo[i], hi[i])
                })
                .collect()
        })
        .collect())
}
