//! # jpp-sdf: exact signed distance fields from partial-view point clouds
//!
//! Every collision constraint in jpp asks one question: how far is this
//! point from the scene, and which way is out? This crate answers it from
//! depth-camera point clouds:
//!
//! 1. [`Grid`]: a regular voxel grid over the workspace (metres).
//! 2. [`Fill`]: how observed points become occupied voxels, given that a
//!    camera sees only the surfaces facing it.
//! 3. [`Sdf`]: occupancy and its exact signed Euclidean distance transform,
//!    truncated, updated incrementally as objects are placed or picked up.
//! 4. [`DistanceField`]: distances and finite-difference gradients,
//!    queried at arbitrary points by trilinear interpolation, one point or a
//!    batch in parallel.
//!
//! The paper this project follows (Sec. IV-C) grows its field by brushfire,
//! one voxel per pass, which measures chessboard distance; here distances
//! are Euclidean and exact (see [`Sdf`] for the convention).
//!
//! Signs: positive outside (free space), negative inside. Units: metres.
//!
//! ```
//! use jpp_sdf::{synthetic, Fill, Grid, Sdf};
//!
//! let scene = synthetic::tabletop(1, 4, 160, 120);
//! let grid = Grid::from_bounds(scene.min, scene.max, 0.01)?;
//! let fill = Fill::Occlusion { camera: scene.camera, thickness: 0.03 };
//! let (sdf, update) = Sdf::from_points(grid, 0.1, &scene.points, &fill)?;
//! assert!(update.points.used > 10_000);
//! let above_table = sdf.field().sample(&nalgebra::Point3::new(0.02, 0.28, 0.05));
//! assert!(above_table.distance > 0.0);
//! # Ok::<(), jpp_sdf::Error>(())
//! ```
#![warn(missing_docs)]

mod edt;
mod error;
mod field;
pub mod fill;
mod grid;
mod point;
mod sdf;
pub mod synthetic;

pub use error::{Error, Result};
pub use field::{DistanceField, Gradient, Sample};
pub use fill::Fill;
pub use grid::{Grid, MAX_VOXELS, VoxelBox};
pub use point::ToPoint3;
pub use sdf::{BYTES_PER_VOXEL, MAX_AXIS, PointStats, Sdf, Update};
