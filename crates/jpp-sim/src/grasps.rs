//! Grasp families for the bundled hand, in the world frame: top grasps
//! (approach straight down, pinching across a horizontal axis) and side
//! grasps (horizontal approach towards the object's axis). The planner's
//! grasp prior learns from grasps like these; tests use them as known
//! good and bad grasps.

use jpp_core::grasp::palm_rotation;
use nalgebra::{Isometry3, UnitQuaternion, Vector3};

use crate::exec::Grasp;
use crate::hand::HandModel;
use crate::pose::Pose;

/// Where the hand's parts are along the approach axis (palm +x), from its
/// model.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HandReach {
    /// x of the palm face (the finger bases), metres.
    pub palm_face: f64,
    /// x of the fingertips at zero flexion, metres.
    pub fingertips: f64,
}

impl HandReach {
    /// Reads the reach off a hand model: the finger bases and the farthest
    /// point of the distal links' collision boxes at zero flexion.
    pub fn of(hand: &HandModel) -> Self {
        let mut face = f64::INFINITY;
        let mut tips: f64 = 0.0;
        for f in &hand.fingers {
            let base = f.base(0.0);
            face = face.min(base.translation.x);
            let distal = base * f.distal_origin;
            for (x, g) in &f.distal {
                tips = tips.max(x_reach(&(distal * x), g));
            }
        }
        Self { palm_face: face, fingertips: tips }
    }
}

/// The largest x of a posed primitive.
fn x_reach(c: &Isometry3<f64>, g: &jpp_core::robot::Geometry) -> f64 {
    use jpp_core::robot::Geometry;
    let m = c.rotation.to_rotation_matrix();
    let ext = match g {
        Geometry::Box { half_extents: h } => (0..3).map(|k| (m[(0, k)] * h[k]).abs()).sum::<f64>(),
        Geometry::Sphere { radius } => *radius,
        Geometry::Cylinder { radius, length } => {
            let a = m[(0, 2)].abs();
            a * length / 2.0 + radius * (1.0 - a * a).max(0.0).sqrt()
        }
        Geometry::Capsule { radius, length } => m[(0, 2)].abs() * length / 2.0 + radius,
        Geometry::Mesh { .. } => 0.0,
    };
    c.translation.x + ext
}

/// The palm orientation for an approach and a pinch direction; the
/// families below always pass perpendicular, non-zero axes.
fn frame(approach: Vector3<f64>, pinch: Vector3<f64>) -> UnitQuaternion<f64> {
    palm_rotation(&approach, &pinch).unwrap_or_else(|_| UnitQuaternion::identity())
}

/// A top grasp of an object whose top is at height `top` (world z) above
/// the point (x, y) = `centre`: the palm approaches straight down,
/// fingers 1–2 and 3 pinch across the horizontal direction at angle
/// `yaw` (radians, from world x), fingertips `depth` below the top.
pub fn top_grasp(reach: &HandReach, centre: [f64; 2], top: f64, yaw: f64, depth: f64, preshape: f64) -> Grasp {
    let q = frame(-Vector3::z(), Vector3::new(yaw.cos(), yaw.sin(), 0.0));
    let z = top - depth + reach.fingertips;
    let x = Isometry3::from_parts(Vector3::new(centre[0], centre[1], z).into(), q);
    Grasp { palm: Pose::from_iso(&x), preshape }
}

/// A side grasp: the palm approaches horizontally from azimuth `azimuth`
/// (radians; the palm starts on that side of the object) towards the
/// vertical axis through `centre`, at height `z`, pinching horizontally;
/// the palm face stops `standoff` from the axis.
pub fn side_grasp(reach: &HandReach, centre: [f64; 2], z: f64, azimuth: f64, standoff: f64, preshape: f64) -> Grasp {
    let out = Vector3::new(azimuth.cos(), azimuth.sin(), 0.0);
    let q = frame(-out, Vector3::new(-azimuth.sin(), azimuth.cos(), 0.0));
    let p = Vector3::new(centre[0], centre[1], z) + out * (standoff + reach.palm_face);
    Grasp { palm: Pose::from_iso(&Isometry3::from_parts(p.into(), q)), preshape }
}
