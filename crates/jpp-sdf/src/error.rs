//! The error type of `jpp-sdf`.

/// What can go wrong when building, updating or querying a field.
///
/// Bad input is reported here and leaves the field unchanged; nothing in this
/// crate panics on user data but a voxel outside the grid handed to the
/// voxel accessors (`Sdf::count`, `Sdf::is_occupied`,
/// `DistanceField::voxel_distance`, `voxel_gradient`), which panic as a
/// slice index would (`Grid::checked_index` checks one first).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// The voxel size must be finite and positive (metres).
    #[error("voxel size must be finite and > 0, got {0}")]
    InvalidVoxelSize(f64),
    /// The grid bounds must be finite with `min < max` on every axis.
    #[error("grid bounds must be finite with min < max on every axis, got min {min:?}, max {max:?}")]
    InvalidBounds {
        /// Requested minimum corner (metres).
        min: [f64; 3],
        /// Requested maximum corner (metres).
        max: [f64; 3],
    },
    /// A grid needs at least one voxel along every axis.
    #[error("grid dimensions must all be >= 1, got {0:?}")]
    EmptyGrid([usize; 3]),
    /// The grid has more voxels than allowed.
    #[error("grid of {voxels} voxels exceeds the budget of {budget} voxels")]
    TooManyVoxels {
        /// Voxels the grid would have.
        voxels: u128,
        /// The largest number allowed.
        budget: u128,
    },
    /// A grid axis is too long for the integer distance transform.
    #[error("grid axis {axis} has {len} voxels; at most {max} are supported")]
    AxisTooLong {
        /// 0, 1 or 2 for x, y, z.
        axis: usize,
        /// Voxels along it.
        len: usize,
        /// The most supported.
        max: usize,
    },
    /// The memory a field of the grid needs cannot be allocated: the
    /// allocator refused it, before anything was written (a grid of many
    /// more voxels than the machine has memory for, say).
    #[error(
        "a field of {voxels} voxels needs about {:.1} GiB, and this machine would not allocate it; \
         coarsen the voxel size or shrink the bounds",
        *bytes as f64 / 1073741824.0
    )]
    OutOfMemory {
        /// Voxels of the grid.
        voxels: usize,
        /// Bytes asked for.
        bytes: usize,
    },
    /// The truncation distance must be finite and positive (metres).
    #[error("truncation must be finite, > 0 and at most f32::MAX (it is stored as f32), got {0}")]
    InvalidTruncation(f64),
    /// A fill mode parameter is not finite or out of range.
    #[error("invalid {fill} fill: {parameter} = {value}")]
    InvalidFill {
        /// The fill mode (`occlusion`, `support`, `tabletop`).
        fill: &'static str,
        /// The offending parameter.
        parameter: &'static str,
        /// Its value.
        value: f64,
    },
    /// `remove_points` was asked to remove occupancy that is not there, e.g.
    /// points (or a fill mode) different from those that were added.
    #[error(
        "cannot remove points: voxel {voxel:?} holds {held} contributions, {requested} requested; \
         remove exactly the points and fill that were added"
    )]
    NotPresent {
        /// The first voxel found short, as (i, j, k).
        voxel: [usize; 3],
        /// Contributions it holds.
        held: u32,
        /// Contributions the removal asked for.
        requested: u32,
    },
    /// A voxel would hold more than `u32::MAX` contributions.
    #[error("voxel {0:?} would hold more than u32::MAX point contributions")]
    CountOverflow([usize; 3]),
    /// A distance handed to a field is NaN.
    #[error("distance {index} is NaN")]
    NanDistance {
        /// Its index in the slice (C order).
        index: usize,
    },
    /// Two slices that must have equal length do not.
    #[error("length mismatch: {what} has {got} elements, expected {expected}")]
    LengthMismatch {
        /// Which argument.
        what: &'static str,
        /// The length expected.
        expected: usize,
        /// The length given.
        got: usize,
    },
}

/// `Result` with this crate's [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;
