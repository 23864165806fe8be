//! # jpp-server: the `jpp` binary's library
//!
//! Subcommands live here as functions taking parsed arguments, so that the
//! binary, tests and other tools drive the same code:
//!
//! - `jpp sdf`: build a signed distance field from a cloud file
//!   ([`sdf_cmd`]).
//! - `jpp fk`, `jpp ik`: kinematics of a URDF chain ([`kin_cmd`]).
//! - `jpp grasp`: ranked grasps for an object cloud from the grasp
//!   networks ([`grasp_cmd`]).
//! - `jpp plan`, `jpp demo`: a pick-and-place plan from cloud files, or
//!   of the bundled scene, as JSON with a top-view PNG ([`plan_cmd`]).
//!
//! - `jpp bench`: the paper's experiments, planned and executed in
//!   jpp-sim's physics ([`bench_cmd`]).
//!
//! - `jpp serve`, `jpp replay`: the planning daemon on Zenoh with its
//!   protobuf API ([`api`]), persistent scenes, MCAP logs, and the replay
//!   of a log ([`daemon`]).
#![warn(missing_docs)]

/// The protobuf API and its conversions (the `jpp-api` crate).
pub use jpp_api as api;
pub mod bench_cmd;
pub mod cli;
pub use jpp_api::cloud_io;
pub mod daemon;
pub mod grasp_cmd;
pub mod kin_cmd;
pub mod plan_cmd;
mod plan_png;
pub mod sdf_cmd;
mod slice_png;
pub mod staged;
