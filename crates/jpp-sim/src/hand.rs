//! The hand, read from the same URDF the planner uses: the palm's
//! collision shapes, and for each finger the proximal and distal links'
//! shapes, joint frames, axes, limits and the distal coupling ratio.
//!
//! The default is the bundled iiwa7_reflex robot; any URDF with a palm
//! link and fingers named the same way (`<prefix>proximal_k`,
//! `<prefix>distal_k`) works.

use std::path::{Path, PathBuf};

use jpp_core::robot::{Chain, Geometry, RobotModel};
use nalgebra::{Isometry3, Unit, Vector3};

use crate::arm::{PosedSolid, solid_of};
use crate::{Error, Result};

/// One finger: proximal link on a flexion joint, distal link on a joint
/// that follows it.
#[derive(Clone, Debug)]
pub struct FingerModel {
    /// Chain from the palm to the proximal link (preshape, flexion).
    chain: Chain,
    /// Flexion axis in the proximal link frame.
    pub flex_axis: Unit<Vector3<f64>>,
    /// Flexion limits (radians).
    pub flex_limits: [f64; 2],
    /// Proximal link collision shapes.
    pub proximal: Vec<(Isometry3<f64>, Geometry)>,
    /// Distal joint frame in the proximal link frame.
    pub distal_origin: Isometry3<f64>,
    /// Distal joint axis in the distal link frame.
    pub distal_axis: Unit<Vector3<f64>>,
    /// Distal joint limits (radians).
    pub distal_limits: [f64; 2],
    /// Distal angle per radian of flexion (the tendon coupling).
    pub distal_ratio: f64,
    /// Distal link collision shapes.
    pub distal: Vec<(Isometry3<f64>, Geometry)>,
}

impl FingerModel {
    /// Pose of the proximal link in the palm frame at zero flexion, for a
    /// preshape angle (ignored by fingers that do not swivel).
    pub fn base(&self, preshape: f64) -> Isometry3<f64> {
        let q: Vec<f64> = if self.chain.dof() == 2 { vec![preshape, 0.0] } else { vec![0.0] };
        self.chain.tip_pose(&q).unwrap_or_else(|_| Isometry3::identity())
    }
}

/// Palm and fingers.
#[derive(Clone, Debug)]
pub struct HandModel {
    /// Palm collision shapes, in the palm frame.
    pub palm: Vec<(Isometry3<f64>, Geometry)>,
    /// The fingers.
    pub fingers: Vec<FingerModel>,
    /// Preshape limits (radians).
    pub preshape_limits: [f64; 2],
}

/// The bundled robot's URDF.
pub fn bundled_urdf() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/robots/iiwa7_reflex/iiwa7_reflex.urdf")
}

impl HandModel {
    /// The bundled robot's hand.
    pub fn bundled() -> Result<Self> {
        let model = RobotModel::from_urdf_file(&bundled_urdf(), &[])?;
        Self::from_model(&model, "reflex_")
    }

    /// Reads the hand of `model`: links `<prefix>palm`, `<prefix>proximal_k`
    /// and `<prefix>distal_k` for k = 1, 2, …
    pub fn from_model(model: &RobotModel, prefix: &str) -> Result<Self> {
        let palm_name = format!("{prefix}palm");
        let palm = model.link(&palm_name)?;
        let mut fingers = Vec::new();
        // The preshape's limits: the first finger that has one (its joint,
        // or the joint it mimics, is the chain's first variable).
        let mut preshape_limits: Option<[f64; 2]> = None;
        for k in 1.. {
            let (pn, dn) = (format!("{prefix}proximal_{k}"), format!("{prefix}distal_{k}"));
            let Ok(p) = model.link(&pn) else { break };
            let d = model.link(&dn)?;
            let chain = Chain::new(model, &palm_name, &pn)?;
            if !(1..=2).contains(&chain.dof()) {
                return Err(Error::Invalid(format!(
                    "finger {k}: {} joints from {palm_name} to {pn}; expected flexion and at most a preshape",
                    chain.dof()
                )));
            }
            let flex = joint_of(model, p)?;
            let dist = joint_of(model, d)?;
            if chain.dof() == 2 && preshape_limits.is_none() {
                preshape_limits = Some([chain.lower()[0], chain.upper()[0]]);
            }
            let ratio = dist.mimic.map_or(1.0, |m| m.multiplier);
            fingers.push(FingerModel {
                flex_axis: flex.axis,
                flex_limits: [flex.lower, flex.upper],
                proximal: model.links[p].collision.clone(),
                distal_origin: dist.origin,
                distal_axis: dist.axis,
                distal_limits: [dist.lower, dist.upper],
                distal_ratio: ratio,
                distal: model.links[d].collision.clone(),
                chain,
            });
        }
        if fingers.is_empty() {
            return Err(Error::Invalid(format!("robot {:?} has no links named {prefix}proximal_1", model.name)));
        }
        let preshape_limits = preshape_limits.unwrap_or([0.0, 0.0]);
        Ok(Self { palm: model.links[palm].collision.clone(), fingers, preshape_limits })
    }

    /// The open hand's collision shapes in the palm frame, at a preshape
    /// and every finger at zero flexion (as the physics starts it), each
    /// named: `palm`, then `finger_k` (k from 1) for both of a finger's
    /// links. For checking the hand where it is not simulated (the way to
    /// the pre-grasp).
    pub fn open_shapes(&self, preshape: f64) -> Result<Vec<(String, PosedSolid)>> {
        let posed = |at: Isometry3<f64>, (x, g): &(Isometry3<f64>, Geometry)| -> Result<PosedSolid> {
            let (s, y) = solid_of(g)?;
            Ok((s, at * x * y))
        };
        let mut out = Vec::new();
        for link in &self.palm {
            out.push(("palm".to_string(), posed(Isometry3::identity(), link)?));
        }
        for (k, f) in self.fingers.iter().enumerate() {
            let x_pp = f.base(preshape);
            let x_pd = x_pp * f.distal_origin;
            let name = format!("finger_{}", k + 1);
            for link in &f.proximal {
                out.push((name.clone(), posed(x_pp, link)?));
            }
            for link in &f.distal {
                out.push((name.clone(), posed(x_pd, link)?));
            }
        }
        Ok(out)
    }
}

fn joint_of(model: &RobotModel, link: usize) -> Result<jpp_core::robot::Joint> {
    let j = model.links[link]
        .parent_joint
        .ok_or_else(|| Error::Invalid(format!("link {:?} has no parent joint", model.links[link].name)))?;
    Ok(model.joints[j].clone())
}
