//! The robot as the planner sees it: the arm chain to the palm, and
//! collision spheres on the arm and the hand (fingers open at a preshape),
//! all with Jacobians, in the world frame.

use std::collections::HashMap;

use nalgebra::{Isometry3, Matrix3xX, Point3, Vector3};

use crate::robot::{Chain, IkOptions, IkStatus, IkTarget, RobotModel, SphereSet, solve_ik};
use crate::{Error, Result};

/// Link names the planner needs from a URDF (the bundled robot's by default).
#[derive(Clone, Debug)]
pub struct RobotLinks {
    /// Root of the arm.
    pub base: String,
    /// The palm: +x is the approach axis, +z the pinch axis (see [`crate::grasp`]).
    pub palm: String,
    /// Tips of the fingers (the spheres cover every link from `base` to each).
    pub fingertips: Vec<String>,
    /// The joint that sets the preshape.
    pub preshape_joint: String,
}

impl Default for RobotLinks {
    fn default() -> Self {
        Self {
            base: "iiwa_link_0".into(),
            palm: "reflex_palm".into(),
            fingertips: (1..=3).map(|k| format!("reflex_distal_{k}")).collect(),
            preshape_joint: "reflex_preshape".into(),
        }
    }
}

/// Positions of points on the robot and their Jacobians.
#[derive(Clone, Debug, Default)]
pub struct SpherePoses {
    /// Centres in the world frame.
    pub centers: Vec<Point3<f64>>,
    /// Per centre a 3 × (dof + 1) Jacobian w.r.t. `[q | preshape]`, row-major.
    pub jacobians: Vec<f64>,
}

/// Arm and hand for planning.
#[derive(Clone, Debug)]
pub struct HandArm {
    arm: Chain,
    spheres: SphereSet,
    /// For each sphere variable, its column in `[q | preshape]` (None: a finger flexion, held at 0).
    columns: Vec<Option<usize>>,
    /// Whether each sphere lies on the hand (palm or finger), not the arm.
    pub on_hand: Vec<bool>,
    /// `X_WB`: the robot base in the world.
    pub base: Isometry3<f64>,
    /// Preshape limits (radians).
    pub preshape_limits: [f64; 2],
    /// A comfortable configuration: the start of motions and the seed of IK.
    pub home: Vec<f64>,
}

impl HandArm {
    /// The bundled iiwa 7 with its three-finger hand, based at `base`.
    pub fn bundled(base: Isometry3<f64>) -> Result<Self> {
        Self::new(&RobotModel::bundled()?, &RobotLinks::default(), base)
    }

    /// The planner's robot from a model and the names of its parts.
    pub fn new(model: &RobotModel, links: &RobotLinks, base: Isometry3<f64>) -> Result<Self> {
        let arm = Chain::new(model, &links.base, &links.palm)?;
        if arm.dof() == 0 {
            return Err(Error::InvalidInput(format!(
                "the arm from '{}' to '{}' has no moving joint",
                links.base, links.palm
            )));
        }
        let tips: Vec<&str> = links.fingertips.iter().map(String::as_str).collect();
        let spheres = SphereSet::new(model, &links.base, &tips, &HashMap::new())?;
        let n = arm.dof();
        let columns: Vec<Option<usize>> = spheres
            .centers
            .joint_names()
            .iter()
            .map(|name| {
                if let Some(i) = arm.joint_names().iter().position(|a| a == name) {
                    Some(i)
                } else if *name == links.preshape_joint {
                    Some(n)
                } else {
                    None
                }
            })
            .collect();
        let preshape = model.joint(&links.preshape_joint)?;
        let preshape_limits = [model.joints[preshape].lower, model.joints[preshape].upper];
        // Spheres on the links beyond the palm are the hand's.
        let palm = model.link(&links.palm)?;
        let mut hand_links = vec![false; model.links.len()];
        hand_links[palm] = true;
        for tip in &links.fingertips {
            let path = model.path(palm, model.link(tip)?)?;
            for j in path {
                hand_links[model.joints[j].child] = true;
            }
        }
        let mut on_hand = Vec::new();
        crate::robot::TreePoints::new(model, &links.base, &tips, |link| {
            let k = model.link(&link.name)?;
            let count = crate::robot::cover(&link.collision, &link.name)?.len();
            on_hand.extend(std::iter::repeat_n(hand_links[k], count));
            Ok(vec![])
        })?;
        if on_hand.len() != spheres.radii.len() {
            return Err(Error::InvalidInput("sphere bookkeeping: hand flags do not match the spheres".into()));
        }
        let home = if n == 7 { vec![0.0, 0.6, 0.0, -1.4, 0.0, 1.1, 0.0] } else { vec![0.0; n] }
            .iter()
            .zip(arm.lower().iter().zip(arm.upper()))
            .map(|(q, (&l, &h)): (&f64, (&f64, &f64))| q.clamp(l, h))
            .collect();
        Ok(Self { arm, spheres, columns, on_hand, base, preshape_limits, home })
    }

    /// Arm degrees of freedom.
    pub fn dof(&self) -> usize {
        self.arm.dof()
    }

    /// The arm chain (base frame).
    pub fn arm(&self) -> &Chain {
        &self.arm
    }

    /// Sphere radii (metres).
    pub fn radii(&self) -> &[f64] {
        &self.spheres.radii
    }

    /// Checks a joint vector's length and finiteness.
    fn check_q(&self, q: &[f64]) -> Result<()> {
        if q.len() != self.dof() {
            return Err(Error::SizeMismatch { what: "arm joint vector".into(), expected: self.dof(), got: q.len() });
        }
        if q.iter().any(|v| !v.is_finite()) {
            return Err(Error::InvalidInput("arm joint vector has a non-finite value".into()));
        }
        Ok(())
    }

    /// Palm pose `X_WP` in the world.
    pub fn palm(&self, q: &[f64]) -> Result<Isometry3<f64>> {
        self.check_q(q)?;
        Ok(self.base * self.arm.tip_pose(q)?)
    }

    /// Palm pose and its Jacobians in the world: `linear` (3 × dof) the
    /// velocity of the palm origin, `angular` (3 × dof) its angular velocity.
    pub fn palm_jacobian(&self, q: &[f64]) -> Result<(Isometry3<f64>, Matrix3xX<f64>, Matrix3xX<f64>)> {
        self.check_q(q)?;
        let n = self.dof();
        let mut frames = vec![Isometry3::identity(); self.arm.len()];
        self.arm.fk(q, &mut frames)?;
        let tip = *frames.last().ok_or_else(|| Error::InvalidInput("the arm chain has no joints".into()))?;
        let (mut lin, mut ang) = (vec![0.0; 3 * n], vec![0.0; 3 * n]);
        self.arm.jacobian(&frames, frames.len() - 1, &(tip * Point3::origin()), &mut lin, &mut ang);
        let r = self.base.rotation.to_rotation_matrix();
        let lin = r.matrix() * Matrix3xX::from_row_slice(&lin);
        let ang = r.matrix() * Matrix3xX::from_row_slice(&ang);
        Ok((self.base * tip, lin, ang))
    }

    /// Sphere centres in the world at arm configuration `q` and preshape
    /// `s`, fingers open, with Jacobians w.r.t. `[q | s]`.
    pub fn spheres(&self, q: &[f64], s: f64, out: &mut SpherePoses) -> Result<()> {
        self.check_q(q)?;
        let n = self.dof();
        let vars = self.columns.len();
        let mut x = vec![0.0; vars];
        for (v, c) in self.columns.iter().enumerate() {
            x[v] = match c {
                Some(i) if *i < n => q[*i],
                Some(_) => s,
                None => 0.0,
            };
        }
        let m = self.spheres.radii.len();
        let mut local = vec![Point3::origin(); m];
        let mut jac = vec![0.0; m * 3 * vars];
        self.spheres.centers.eval(&x, &mut local, &mut jac)?;
        let r = self.base.rotation.to_rotation_matrix();
        out.centers.clear();
        out.centers.extend(local.iter().map(|p| self.base * p));
        out.jacobians.clear();
        out.jacobians.resize(m * 3 * (n + 1), 0.0);
        for i in 0..m {
            for (v, c) in self.columns.iter().enumerate() {
                let Some(c) = *c else { continue };
                let col =
                    Vector3::new(jac[i * 3 * vars + v], jac[i * 3 * vars + vars + v], jac[i * 3 * vars + 2 * vars + v]);
                let w = r * col;
                for row in 0..3 {
                    out.jacobians[i * 3 * (n + 1) + row * (n + 1) + c] += w[row];
                }
            }
        }
        Ok(())
    }

    /// IK for a world palm pose from `seed`; `None` unless it converges to
    /// 1 mm and 0.01 rad.
    pub fn ik(&self, palm: &Isometry3<f64>, seed: &[f64], restarts: usize, rng_seed: u64) -> Option<Vec<f64>> {
        let target = IkTarget::pose(&(self.base.inverse() * palm));
        let opts = IkOptions {
            max_iterations: 200,
            restarts,
            position_tolerance: 1e-3,
            orientation_tolerance: 1e-2,
            seed: rng_seed,
        };
        let r = solve_ik(&self.arm, &target, seed, &opts).ok()?;
        (r.status == IkStatus::Converged).then_some(r.q)
    }

    /// IK for a world palm pose from `seed`, without restarts, converged
    /// to 1e-12 m and rad: a configuration that reaches the pose to
    /// rounding, for a planned configuration found again on another branch.
    pub fn ik_exact(&self, palm: &Isometry3<f64>, seed: &[f64]) -> Option<Vec<f64>> {
        let target = IkTarget::pose(&(self.base.inverse() * palm));
        let opts = IkOptions {
            max_iterations: 100,
            restarts: 0,
            position_tolerance: 1e-12,
            orientation_tolerance: 1e-12,
            seed: 0,
        };
        let r = solve_ik(&self.arm, &target, seed, &opts).ok()?;
        (r.status == IkStatus::Converged).then_some(r.q)
    }

    /// Whether `q` is within the arm's joint limits (with `tol` radians of slack).
    pub fn within_limits(&self, q: &[f64], tol: f64) -> bool {
        q.len() == self.dof()
            && q.iter()
                .zip(self.arm.lower().iter().zip(self.arm.upper()))
                .all(|(v, (&l, &h))| *v >= l - tol && *v <= h + tol)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn robot() -> HandArm {
        HandArm::bundled(Isometry3::translation(0.1, -0.2, 0.05)).unwrap()
    }

    #[test]
    fn palm_jacobian_matches_central_differences() {
        let r = robot();
        let q = [0.3, 0.5, -0.2, -1.2, 0.4, 0.9, 0.1];
        let (_, lin, ang) = r.palm_jacobian(&q).unwrap();
        let h = 1e-6;
        for j in 0..7 {
            let (mut a, mut b) = (q, q);
            a[j] += h;
            b[j] -= h;
            let (xa, xb) = (r.palm(&a).unwrap(), r.palm(&b).unwrap());
            let dv = (xa.translation.vector - xb.translation.vector) / (2.0 * h);
            let dr = (xa.rotation * xb.rotation.inverse()).scaled_axis() / (2.0 * h);
            for k in 0..3 {
                assert!((dv[k] - lin[(k, j)]).abs() < 1e-6, "linear {k},{j}");
                assert!((dr[k] - ang[(k, j)]).abs() < 1e-6, "angular {k},{j}");
            }
        }
    }

    #[test]
    fn sphere_jacobians_match_central_differences_and_hand_moves_with_preshape() {
        let r = robot();
        let q = [0.3, 0.5, -0.2, -1.2, 0.4, 0.9, 0.1];
        let s = 0.4;
        let mut p = SpherePoses::default();
        r.spheres(&q, s, &mut p).unwrap();
        let m = p.centers.len();
        assert!(m > 10);
        assert!(r.on_hand.iter().any(|&h| h) && r.on_hand.iter().any(|&h| !h));
        let h = 1e-6;
        let (mut pa, mut pb) = (SpherePoses::default(), SpherePoses::default());
        for j in 0..8 {
            let (mut a, mut b) = (q.to_vec(), q.to_vec());
            let (mut sa, mut sb) = (s, s);
            if j < 7 {
                a[j] += h;
                b[j] -= h;
            } else {
                sa += h;
                sb -= h;
            }
            r.spheres(&a, sa, &mut pa).unwrap();
            r.spheres(&b, sb, &mut pb).unwrap();
            for i in 0..m {
                let d = (pa.centers[i] - pb.centers[i]) / (2.0 * h);
                for k in 0..3 {
                    let an = p.jacobians[i * 24 + k * 8 + j];
                    assert!((d[k] - an).abs() < 1e-6, "sphere {i} row {k} var {j}: {} vs {an}", d[k]);
                }
            }
        }
        // Arm spheres do not move with the preshape; some hand spheres do.
        let moved: Vec<bool> =
            (0..m).map(|i| p.jacobians[i * 24 + 7].abs() + p.jacobians[i * 24 + 15].abs() > 1e-9).collect();
        assert!(moved.iter().zip(&r.on_hand).all(|(mv, hand)| !mv || *hand));
        assert!(moved.iter().any(|&mv| mv));
    }

    #[test]
    fn ik_round_trip_in_the_world_frame() {
        let r = robot();
        let q = [0.3, 0.5, -0.2, -1.2, 0.4, 0.9, 0.1];
        let x = r.palm(&q).unwrap();
        let back = r.ik(&x, &r.home, 20, 1).unwrap();
        let y = r.palm(&back).unwrap();
        assert!((x.translation.vector - y.translation.vector).norm() < 1e-3);
    }

    #[test]
    fn ik_exact_reaches_the_pose_to_rounding_on_the_seed_branch() {
        let r = robot();
        let q = [0.3, 0.5, -0.2, -1.2, 0.4, 0.9, 0.1];
        let x = r.palm(&q).unwrap();
        // From a seed a little off, and from the coarse IK's answer.
        let seed: Vec<f64> = q.iter().map(|v| v + 0.05).collect();
        let coarse = r.ik(&x, &seed, 0, 1).unwrap();
        for from in [seed, coarse] {
            let exact = r.ik_exact(&x, &from).unwrap();
            let y = r.palm(&exact).unwrap();
            assert!((x.translation.vector - y.translation.vector).norm() < 1e-10);
            assert!(x.rotation.angle_to(&y.rotation) < 1e-10);
            // It stays near the seed rather than jumping branch.
            assert!(exact.iter().zip(&from).all(|(a, b)| (a - b).abs() < 0.2), "{exact:?}");
        }
        // An unreachable pose has no answer.
        let far = Isometry3::translation(5.0, 0.0, 0.0) * x;
        assert!(r.ik_exact(&far, &q).is_none());
    }
}
