//! Robot model: URDF kinematic trees, serial chains with forward
//! kinematics and Jacobians, inverse kinematics, collision spheres and
//! surface points.
//!
//! Frames and units: metres and radians; `X_AB` is the pose of frame B in
//! frame A; chain results are in the chain's base-link frame.
//!
//! The bundled robot, `assets/robots/iiwa7_reflex/`, is a KUKA iiwa 7 with
//! a ReFlex-like hand (see its README for frames).

mod chain;
mod ik;
mod model;
mod spheres;

pub use chain::{Chain, JointAxis};
pub use ik::{IkOptions, IkResult, IkStatus, IkTarget, solve_ik};
pub use model::{Geometry, Joint, JointKind, Link, Mimic, RobotModel};
pub use spheres::{SphereSet, TreePoints, cover, parse_sphere_sidecar, surface_points};
