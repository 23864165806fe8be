//! Serial chains: forward kinematics and Jacobians.

use nalgebra::{Isometry3, Point3, Translation3, Unit, UnitQuaternion, Vector3};

use super::model::{JointKind, RobotModel};
use crate::{Error, Result};

/// A moving joint's axis in the base frame (see [`Chain::axes`]).
#[derive(Clone, Copy, Debug)]
pub struct JointAxis {
    /// Unit axis in the base frame.
    pub axis: Vector3<f64>,
    /// A point on the axis (the joint frame's origin), base frame.
    pub origin: Point3<f64>,
    /// The chain variable moving it.
    pub var: usize,
    /// Its mimic multiplier (1 for a variable's own joint).
    pub multiplier: f64,
    /// Translation rather than rotation.
    pub prismatic: bool,
}

impl JointAxis {
    /// Velocity of point `p` per unit of the joint's own motion.
    #[inline]
    pub fn point_velocity(&self, p: &Point3<f64>) -> Vector3<f64> {
        if self.prismatic { self.axis } else { self.axis.cross(&(p - self.origin)) }
    }
}

/// One joint of a chain, with how it moves.
#[derive(Clone, Debug)]
struct Step {
    origin: Isometry3<f64>,
    axis: Unit<Vector3<f64>>,
    kind: JointKind,
    /// `(variable, multiplier, offset)`: the joint's position is
    /// `multiplier · q[variable] + offset`; `None` for fixed joints.
    var: Option<(usize, f64, f64)>,
}

/// The joints from a base link down to a tip link, with the chain's
/// variables: its movable joints that mimic no other joint, and the joints
/// its mimic joints follow (on the chain or not), in order from the base.
///
/// Frames: `frames[k]` is `X_BLₖ`, the pose in the base frame of the child
/// link of the chain's k-th joint; the last is the tip.
#[derive(Clone, Debug)]
pub struct Chain {
    steps: Vec<Step>,
    /// Link index (in the model) of each step's child.
    links: Vec<usize>,
    names: Vec<String>,
    lower: Vec<f64>,
    upper: Vec<f64>,
}

impl Chain {
    /// The chain from link `base` to link `tip` (by name).
    pub fn new(model: &RobotModel, base: &str, tip: &str) -> Result<Self> {
        let (b, t) = (model.link(base)?, model.link(tip)?);
        let path = model.path(b, t)?;
        let mut steps = Vec::with_capacity(path.len());
        let (mut names, mut lower, mut upper) = (Vec::new(), Vec::new(), Vec::new());
        // Variable index of each model joint that is a chain variable.
        let mut var_of = vec![None; model.joints.len()];
        for &j in &path {
            let joint = &model.joints[j];
            let var = match (joint.kind, joint.mimic) {
                (JointKind::Fixed, _) => None,
                (_, Some(m)) => {
                    // A joint mimicking one off the chain (finger 2's swivel
                    // follows finger 1's preshape) makes that joint a variable.
                    let v = *var_of[m.joint].get_or_insert_with(|| {
                        let master = &model.joints[m.joint];
                        names.push(master.name.clone());
                        lower.push(master.lower);
                        upper.push(master.upper);
                        names.len() - 1
                    });
                    Some((v, m.multiplier, m.offset))
                }
                // (A mimic before it on the chain may have made it one already.)
                _ => {
                    let v = *var_of[j].get_or_insert_with(|| {
                        names.push(joint.name.clone());
                        lower.push(joint.lower);
                        upper.push(joint.upper);
                        names.len() - 1
                    });
                    Some((v, 1.0, 0.0))
                }
            };
            steps.push(Step { origin: joint.origin, axis: joint.axis, kind: joint.kind, var });
        }
        let links = path.iter().map(|&j| model.joints[j].child).collect();
        Ok(Self { steps, links, names, lower, upper })
    }

    /// Number of variables.
    pub fn dof(&self) -> usize {
        self.names.len()
    }

    /// Number of joints (frames) in the chain, fixed ones included.
    pub fn len(&self) -> usize {
        self.steps.len()
    }

    /// True for a chain from a link to itself.
    pub fn is_empty(&self) -> bool {
        self.steps.is_empty()
    }

    /// Names of the variables' joints.
    pub fn joint_names(&self) -> &[String] {
        &self.names
    }

    /// Lower joint limits of the variables.
    pub fn lower(&self) -> &[f64] {
        &self.lower
    }

    /// Upper joint limits of the variables.
    pub fn upper(&self) -> &[f64] {
        &self.upper
    }

    /// Model link index of the child of the chain's k-th joint.
    pub fn link_of_frame(&self, k: usize) -> usize {
        self.links[k]
    }

    /// The frame index of a model link on the chain.
    pub fn frame_of_link(&self, link: usize) -> Option<usize> {
        self.links.iter().position(|&l| l == link)
    }

    fn check(&self, q: &[f64]) -> Result<()> {
        if q.len() != self.dof() {
            return Err(Error::SizeMismatch { what: "joint vector".into(), expected: self.dof(), got: q.len() });
        }
        Ok(())
    }

    /// Forward kinematics into `frames` (length [`len`](Self::len)); no allocation.
    pub fn fk(&self, q: &[f64], frames: &mut [Isometry3<f64>]) -> Result<()> {
        self.check(q)?;
        if frames.len() != self.len() {
            return Err(Error::SizeMismatch { what: "frames".into(), expected: self.len(), got: frames.len() });
        }
        let mut x = Isometry3::identity();
        for (step, out) in self.steps.iter().zip(frames.iter_mut()) {
            x *= step.origin;
            if let Some((v, m, o)) = step.var {
                let a = m * q[v] + o;
                x *= match step.kind {
                    JointKind::Prismatic => Isometry3::from_parts(
                        Translation3::from(step.axis.into_inner() * a),
                        UnitQuaternion::identity(),
                    ),
                    _ => {
                        Isometry3::from_parts(Translation3::identity(), UnitQuaternion::from_axis_angle(&step.axis, a))
                    }
                };
            }
            *out = x;
        }
        Ok(())
    }

    /// Pose of the tip in the base frame.
    pub fn tip_pose(&self, q: &[f64]) -> Result<Isometry3<f64>> {
        let mut frames = vec![Isometry3::identity(); self.len()];
        self.fk(q, &mut frames)?;
        Ok(frames.last().copied().unwrap_or_else(Isometry3::identity))
    }

    /// Each joint's world axis, for Jacobians of many points: entry i is
    /// `Some(axis)` for a moving joint, from frames of [`fk`](Self::fk).
    pub fn axes(&self, frames: &[Isometry3<f64>], out: &mut Vec<Option<JointAxis>>) {
        out.clear();
        out.extend((0..self.steps.len()).map(|i| self.axis(frames, i)));
    }

    /// The world axis of the chain's i-th joint, `None` if it is fixed.
    #[inline]
    fn axis(&self, frames: &[Isometry3<f64>], i: usize) -> Option<JointAxis> {
        let step = &self.steps[i];
        let (var, multiplier, _) = step.var?;
        // The joint frame is the parent frame times the origin; the child
        // frame equals it up to the joint's own motion along its axis.
        let joint_frame = if i == 0 { step.origin } else { frames[i - 1] * step.origin };
        Some(JointAxis {
            axis: joint_frame.rotation * step.axis.into_inner(),
            origin: Point3::from(joint_frame.translation.vector),
            var,
            multiplier,
            prismatic: step.kind == JointKind::Prismatic,
        })
    }

    /// Geometric Jacobian of a point fixed on the child link of frame `k`,
    /// at `p_B` (base frame), from frames computed by [`fk`](Self::fk):
    /// `linear` (3 × dof, row-major) is `∂p_B/∂q`, `angular` (3 × dof) the
    /// angular velocity of the link per unit joint velocity.
    ///
    /// # Panics
    /// If `k` is not a frame of the chain (`k >= len()`), `frames` is
    /// shorter than `k + 1`, or `linear` or `angular` is shorter than
    /// `3 × dof`.
    pub fn jacobian(
        &self,
        frames: &[Isometry3<f64>],
        k: usize,
        p_b: &Point3<f64>,
        linear: &mut [f64],
        angular: &mut [f64],
    ) {
        let n = self.dof();
        linear[..3 * n].fill(0.0);
        angular[..3 * n].fill(0.0);
        for a in (0..=k).filter_map(|i| self.axis(frames, i)) {
            let lin = a.point_velocity(p_b);
            let ang = if a.prismatic { Vector3::zeros() } else { a.axis };
            for r in 0..3 {
                linear[r * n + a.var] += a.multiplier * lin[r];
                angular[r * n + a.var] += a.multiplier * ang[r];
            }
        }
    }
}
