//! The grasp model of the joint objective (paper Sec. IV-B, after Lu et
//! al. 2020): an object's partial-view cloud becomes a 32³ occupancy grid
//! in an object-centred frame ([`voxel`]); a grasp is a palm pose and a
//! preshape expressed in the same frame ([`config`]); the networks that
//! score grasps and propose them run in tract ([`model`]). The same code makes
//! the training data (jpp-sim's dataset command) and the network inputs at
//! planning time, so the two cannot drift apart.

pub mod config;
pub mod model;
pub mod voxel;

pub use config::{CONFIG_DIM, GraspConfig, palm_rotation};
pub use model::{Encoding, GraspModel, HeadOutput, Mixture};
pub use voxel::{GRID_SIDE, MIN_POINTS, ObjectFrame, VOXELS, VoxelGrid, voxelize, voxelize_in};
