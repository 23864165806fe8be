//! # jpp-core: joint pick-and-place planning
//!
//! The planner of jpp: it maximises log P(grasp succeeds) + log P(placement
//! succeeds) over the grasp arm configuration, the hand preshape and the
//! place arm configuration, subject to kinematic, footprint and collision
//! constraints (see DESIGN.md §1 and ARCHITECTURE.md).
//!
//! It knows nothing of transport, files or Python: those live in
//! `jpp-server` and `jpp-py`. What is here so far:
//!
//! - [`sdf`]: the signed distance fields that every collision constraint
//!   queries (the `jpp-sdf` crate, re-exported so planner code and users
//!   name one crate).
//! - [`solver`]: the generic constrained optimiser (augmented Lagrangian
//!   around projected BFGS, multi-start) the planner's problem is solved with.
//!
//! - [`robot`]: URDF kinematic trees, serial chains (forward kinematics,
//!   Jacobians) and inverse kinematics, with the bundled iiwa 7 + ReFlex-like hand.
//!
//! - [`grasp`]: the grasp model's input side: the object-centred frame and
//!   32³ voxel grid, and the grasp configuration in that frame.
//!
//! Costs, constraints and planners follow, each as a module of this crate.
#![warn(missing_docs)]

mod error;
pub mod grasp;
pub mod motion;
pub mod planner;
pub mod robot;
pub mod solver;
pub mod stats;

pub use error::{Error, Result};
pub use jpp_sdf as sdf;
