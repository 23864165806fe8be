//! Inverse kinematics by Levenberg–Marquardt within joint limits.
//!
//! The residual is `e = [w_p (p* − p(q)); w_o log(R* R(q)ᵀ)]` (position in
//! metres, orientation as the world-frame rotation vector, radians). Each
//! iteration solves `(JᵀJ + λ (diag JᵀJ + 10⁻⁹ I)) Δq = Jᵀe` (Marquardt's
//! scaling), clamps `q + Δq` to the limits, and keeps the step if `|e|`
//! fell (λ ← λ/3) or rejects it (λ ← 4λ). From the seed, then from random
//! configurations within the limits (deterministic for `IkOptions::seed`),
//! until the target is within tolerance or the restarts run out.

use nalgebra::{DMatrix, DVector, Isometry3, Point3, UnitQuaternion, Vector3};
use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};

use super::chain::Chain;
use crate::{Error, Result};

/// Where the tip should go, in the chain's base frame.
#[derive(Clone, Copy, Debug)]
pub struct IkTarget {
    /// Tip position (metres).
    pub position: Point3<f64>,
    /// Tip orientation; `None` for position-only IK.
    pub orientation: Option<UnitQuaternion<f64>>,
    /// Weight of the position residual (per metre).
    pub position_weight: f64,
    /// Weight of the orientation residual (per radian).
    pub orientation_weight: f64,
}

impl IkTarget {
    /// A full pose target with unit position weight and orientation weight 0.3 (1 rad ≈ 30 cm).
    pub fn pose(x: &Isometry3<f64>) -> Self {
        Self {
            position: Point3::from(x.translation.vector),
            orientation: Some(x.rotation),
            position_weight: 1.0,
            orientation_weight: 0.3,
        }
    }

    /// A position-only target.
    pub fn position(p: Point3<f64>) -> Self {
        Self { position: p, orientation: None, position_weight: 1.0, orientation_weight: 0.0 }
    }
}

/// Options of [`solve_ik`].
#[derive(Clone, Copy, Debug)]
pub struct IkOptions {
    /// Iterations per start.
    pub max_iterations: usize,
    /// Random restarts after the seed.
    pub restarts: usize,
    /// Converged when the position error is at most this (metres)…
    pub position_tolerance: f64,
    /// …and the orientation error at most this (radians).
    pub orientation_tolerance: f64,
    /// Seed of the restarts.
    pub seed: u64,
}

impl Default for IkOptions {
    fn default() -> Self {
        Self { max_iterations: 100, restarts: 30, position_tolerance: 1e-5, orientation_tolerance: 1e-4, seed: 0 }
    }
}

/// Whether IK reached the target.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum IkStatus {
    /// Within both tolerances.
    Converged,
    /// Out of iterations and restarts; the result is the best configuration found.
    NotConverged,
}

/// What [`solve_ik`] found.
#[derive(Clone, Debug)]
pub struct IkResult {
    /// Converged or not.
    pub status: IkStatus,
    /// The joint vector (within limits).
    pub q: Vec<f64>,
    /// Distance of the tip from the target position (metres).
    pub position_error: f64,
    /// Angle between the tip and target orientations (radians; 0 if position-only).
    pub orientation_error: f64,
    /// Iterations over all starts.
    pub iterations: usize,
    /// The start that gave `q`: 1 for the seed, `k + 1` for the `k`-th
    /// random restart.
    pub starts: usize,
}

/// Solves IK for `chain` from `seed` (clamped into the limits).
pub fn solve_ik(chain: &Chain, target: &IkTarget, seed: &[f64], opts: &IkOptions) -> Result<IkResult> {
    let n = chain.dof();
    if chain.is_empty() || n == 0 {
        return Err(Error::InvalidInput(
            "IK needs a chain with a moving joint (its base and tip are one link, or every joint is fixed)".into(),
        ));
    }
    if seed.len() != n {
        return Err(Error::SizeMismatch { what: "IK seed".into(), expected: n, got: seed.len() });
    }
    // (A NaN would make every error NaN and every restart lose to it.)
    if let Some(i) = seed.iter().position(|q| !q.is_finite()) {
        return Err(Error::InvalidInput(format!("IK seed joint {i} is {}", seed[i])));
    }
    let finite = target.position.coords.iter().all(|c| c.is_finite())
        && target.orientation.is_none_or(|r| r.coords.iter().all(|c| c.is_finite()));
    if !finite {
        return Err(Error::InvalidInput(format!("IK target is not finite: {:?}", target.position)));
    }
    for (name, w) in [("position_weight", target.position_weight), ("orientation_weight", target.orientation_weight)] {
        if !(w.is_finite() && w >= 0.0) {
            return Err(Error::InvalidInput(format!("IK target {name} must be finite and >= 0, got {w}")));
        }
    }
    let (lo, hi) = (chain.lower(), chain.upper());
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(opts.seed);
    let mut ws = Workspace::new(chain);
    let within = |pe: f64, oe: f64| pe <= opts.position_tolerance && oe <= opts.orientation_tolerance;
    let score = |pe: f64, oe: f64| pe * target.position_weight.max(1e-12) + oe * target.orientation_weight;
    // The seed first, then random restarts; keep the best.
    let q0: Vec<f64> = seed.iter().zip(lo.iter().zip(hi)).map(|(q, (&l, &h))| q.clamp(l, h)).collect();
    let (q, position_error, orientation_error, mut iterations) = ws.descend(chain, target, q0, opts)?;
    let mut best =
        IkResult { status: IkStatus::NotConverged, q, position_error, orientation_error, iterations: 0, starts: 1 };
    for start in 1..=opts.restarts {
        if within(best.position_error, best.orientation_error) {
            break;
        }
        let q0: Vec<f64> = (0..n).map(|i| restart_joint(lo[i], hi[i], &mut rng)).collect();
        let (q, pe, oe, its) = ws.descend(chain, target, q0, opts)?;
        iterations += its;
        if score(pe, oe) < score(best.position_error, best.orientation_error) {
            best = IkResult { q, position_error: pe, orientation_error: oe, starts: start + 1, ..best };
        }
    }
    if within(best.position_error, best.orientation_error) {
        best.status = IkStatus::Converged;
    }
    best.iterations = iterations;
    Ok(best)
}

/// A random joint value within `[lo, hi]`: uniform over the limits where
/// they span at most one turn, else over one turn of them (every angle a
/// revolute joint can take), the one nearest to `[−π, π]`.
fn restart_joint(lo: f64, hi: f64, rng: &mut Xoshiro256PlusPlus) -> f64 {
    use std::f64::consts::{PI, TAU};
    let (l, h) = if hi - lo <= TAU {
        (lo, hi)
    } else {
        let l = (-PI).clamp(lo, hi - TAU);
        (l, l + TAU)
    };
    if h > l { rng.random_range(l..h) } else { l }
}

struct Workspace {
    frames: Vec<Isometry3<f64>>,
    lin: Vec<f64>,
    ang: Vec<f64>,
}

impl Workspace {
    fn new(chain: &Chain) -> Self {
        let n = chain.dof();
        Self { frames: vec![Isometry3::identity(); chain.len()], lin: vec![0.0; 3 * n], ang: vec![0.0; 3 * n] }
    }

    /// Residual (weighted, 6) and errors at q; fills frames.
    fn residual(&mut self, chain: &Chain, t: &IkTarget, q: &[f64]) -> Result<(DVector<f64>, f64, f64)> {
        chain.fk(q, &mut self.frames)?;
        let tip = self.frames.last().copied().unwrap_or_else(Isometry3::identity);
        let dp = t.position - Point3::from(tip.translation.vector);
        let dr = t.orientation.map_or(Vector3::zeros(), |r| (r * tip.rotation.inverse()).scaled_axis());
        let mut e = DVector::zeros(6);
        e.fixed_rows_mut::<3>(0).copy_from(&(dp * t.position_weight));
        e.fixed_rows_mut::<3>(3).copy_from(&(dr * t.orientation_weight));
        Ok((e, dp.norm(), dr.norm()))
    }

    fn descend(
        &mut self,
        chain: &Chain,
        t: &IkTarget,
        mut q: Vec<f64>,
        opts: &IkOptions,
    ) -> Result<(Vec<f64>, f64, f64, usize)> {
        let n = chain.dof();
        let (lo, hi) = (chain.lower(), chain.upper());
        let (mut e, mut pe, mut oe) = self.residual(chain, t, &q)?;
        let mut lambda = 1e-3;
        let mut its = 0;
        while its < opts.max_iterations && !(pe <= opts.position_tolerance && oe <= opts.orientation_tolerance) {
            its += 1;
            let tip = chain.len().saturating_sub(1);
            let p = Point3::from(self.frames[tip].translation.vector);
            chain.jacobian(&self.frames, tip, &p, &mut self.lin, &mut self.ang);
            let j = DMatrix::from_fn(6, n, |r, c| {
                if r < 3 {
                    self.lin[r * n + c] * t.position_weight
                } else {
                    self.ang[(r - 3) * n + c] * t.orientation_weight
                }
            });
            let jtj = j.transpose() * &j;
            let jte = j.transpose() * &e;
            let mut accepted = false;
            for _ in 0..8 {
                let mut a = jtj.clone();
                for i in 0..n {
                    a[(i, i)] += lambda * (jtj[(i, i)] + 1e-9);
                }
                let Some(dq) = a.cholesky().map(|c| c.solve(&jte)) else {
                    lambda *= 4.0;
                    continue;
                };
                let q_new: Vec<f64> = (0..n).map(|i| (q[i] + dq[i]).clamp(lo[i], hi[i])).collect();
                let (e_new, pe_new, oe_new) = self.residual(chain, t, &q_new)?;
                if e_new.norm() < e.norm() {
                    (q, e, pe, oe) = (q_new, e_new, pe_new, oe_new);
                    lambda = (lambda / 3.0).max(1e-12);
                    accepted = true;
                    break;
                }
                lambda *= 4.0;
            }
            if !accepted {
                break; // stuck: no damping gives a decrease
            }
        }
        Ok((q, pe, oe, its))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn restarts_start_within_the_limits_even_outside_one_turn() {
        use std::f64::consts::{PI, TAU};
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(3);
        let inf = f64::INFINITY;
        // Limits, and the range the draws should cover.
        let cases = [
            ((-1.0, 2.0), (-1.0, 2.0)),
            ((-inf, inf), (-PI, PI)),
            ((-5.0, -3.5), (-5.0, -3.5)),
            ((3.5, 5.0), (3.5, 5.0)),
            ((-inf, -4.0), (-4.0 - TAU, -4.0)),
            ((4.0, inf), (4.0, 4.0 + TAU)),
            ((4.0, 4.0), (4.0, 4.0)),
            // Partly in one turn: all of them, not the sliver inside it.
            ((-5.0, -3.0), (-5.0, -3.0)),
            ((-10.0, -3.0), (-3.0 - TAU, -3.0)),
            ((-5.0, 5.0), (-PI, PI)),
        ];
        for ((lo, hi), (l, h)) in cases {
            let draws: Vec<f64> = (0..400).map(|_| restart_joint(lo, hi, &mut rng)).collect();
            assert!(draws.iter().all(|q| (l..=h).contains(q)), "[{lo}, {hi}]: {draws:?}");
            let (min, max) = draws.iter().fold((inf, -inf), |(a, b), &q| (a.min(q), b.max(q)));
            assert!(max - min >= 0.95 * (h - l), "[{lo}, {hi}]: drawn over {min}..{max}");
        }
    }
}
