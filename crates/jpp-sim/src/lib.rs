//! jpp-sim: a physics world that stands in for the robot.
//!
//! - [`object`]: the object library (YCB-like sizes and procedural
//!   variants, a fixed train/test split);
//! - [`scene`]: tables, robot base, objects in stable poses; a seeded
//!   generator; JSON files;
//! - [`camera`]: a virtual depth camera (parry ray casting, noise,
//!   dropout) giving depth images and segmented partial-view clouds;
//! - [`hand`] and [`world`]: the bundled robot's hand, read from its URDF,
//!   simulated in rapier (kinematic palm, motor-driven fingers);
//! - [`exec`]: grasp labelling and plan execution with the paper's
//!   success criteria; [`arm`]: the arm's collisions along a motion;
//!   [`solid`]: the contact tests of those kinematic checks;
//! - [`bridge`]: the planner's inputs from a scene's cameras, and a plan
//!   as something to execute; [`bench`](mod@bench) and [`report`]: the paper's
//!   experiments as suites of trials, and their tables and plots.
//!
//! The planner (`jpp-core`) does not depend on this crate; this crate uses
//! the planner only to run the benchmark suites.

pub mod arm;
pub mod bench;
pub mod bridge;
pub mod camera;
pub mod cli;
pub mod cloud;
pub mod dataset;
pub mod eval;
pub mod exec;
pub mod grasps;
pub mod hand;
pub mod object;
pub mod pose;
pub mod report;
pub mod scene;
pub mod solid;
pub mod world;

/// Errors of jpp-sim: bad input and I/O. Physical failures (a dropped
/// object, a collision) are outcomes, not errors.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// Input that cannot be simulated, with the reason.
    #[error("{0}")]
    Invalid(String),
    /// Malformed JSON.
    #[error("malformed JSON: {0}")]
    Json(String),
    /// A file could not be read or written.
    #[error("{0}")]
    Io(String),
    /// The robot description.
    #[error(transparent)]
    Robot(#[from] jpp_core::Error),
}

/// Result of jpp-sim.
pub type Result<T> = std::result::Result<T, Error>;
