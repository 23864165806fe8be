//! # jpp-py: Python bindings for jpp
//!
//! Will hold the pyo3 module `jpp._jpp` (numpy clouds in, plans out) and
//! the Python package around it, built with maturin. It stays out of the
//! workspace's `default-members`, so `cargo test` never needs Python. Until
//! the bindings land it only re-exports the planner crate, so that the
//! workspace layout (and `cargo clippy --workspace`) covers it.
#![warn(missing_docs)]

pub use jpp_core as core;
