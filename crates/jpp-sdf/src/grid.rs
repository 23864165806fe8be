//! Regular voxel grids and voxel boxes.

use nalgebra::{Point3, Vector3};

use crate::{Error, Result};

/// The most voxels a grid may have: voxel indices are stored as `u32`.
pub const MAX_VOXELS: usize = u32::MAX as usize;

/// An axis-aligned regular grid of cubic voxels, in world coordinates (metres).
///
/// Voxel `(i, j, k)` covers `[min + (i, j, k)·h, min + (i+1, j+1, k+1)·h)` and
/// has its centre at `min + (i+½, j+½, k+½)·h`; a point `p` falls in voxel
/// `floor((p − min)/h)`. Arrays over the grid are stored in C order, `x`
/// slowest: the linear index of `(i, j, k)` is `(i·ny + j)·nz + k`.
#[derive(Clone, Debug, PartialEq)]
pub struct Grid {
    min: Point3<f64>,
    voxel_size: f64,
    dims: [usize; 3],
}

impl Grid {
    /// A grid with its minimum corner at `min`, voxels of edge `voxel_size`
    /// (metres) and `dims` voxels along x, y and z.
    pub fn new(min: Point3<f64>, voxel_size: f64, dims: [usize; 3]) -> Result<Self> {
        if !(voxel_size.is_finite() && voxel_size > 0.0) {
            return Err(Error::InvalidVoxelSize(voxel_size));
        }
        if !min.iter().all(|v| v.is_finite()) {
            return Err(Error::InvalidBounds { min: min.into(), max: [f64::NAN; 3] });
        }
        if dims.contains(&0) {
            return Err(Error::EmptyGrid(dims));
        }
        let voxels = dims.iter().map(|&d| d as u128).product::<u128>();
        if voxels > MAX_VOXELS as u128 {
            return Err(Error::TooManyVoxels { voxels, budget: MAX_VOXELS as u128 });
        }
        Ok(Self { min, voxel_size, dims })
    }

    /// The smallest grid with voxels of edge `voxel_size` whose minimum corner
    /// is `min` and which covers `max`: `dims = ceil((max − min)/h)` (a
    /// relative slack of 1e-9 keeps `0.8/0.005` at 160 voxels, not 161).
    pub fn from_bounds(min: Point3<f64>, max: Point3<f64>, voxel_size: f64) -> Result<Self> {
        let finite = min.iter().chain(max.iter()).all(|v| v.is_finite());
        if !finite || (0..3).any(|a| min[a] >= max[a]) {
            return Err(Error::InvalidBounds { min: min.into(), max: max.into() });
        }
        if !(voxel_size.is_finite() && voxel_size > 0.0) {
            return Err(Error::InvalidVoxelSize(voxel_size));
        }
        let mut dims = [0usize; 3];
        let n: [f64; 3] = std::array::from_fn(|a| ((max[a] - min[a]) / voxel_size * (1.0 - 1e-9)).ceil().max(1.0));
        if n.iter().product::<f64>() > MAX_VOXELS as f64 {
            // (The count as a float: it can pass u128 at small voxels.)
            let voxels = n.iter().product::<f64>().min(u128::MAX as f64) as u128;
            return Err(Error::TooManyVoxels { voxels, budget: MAX_VOXELS as u128 });
        }
        for a in 0..3 {
            dims[a] = n[a] as usize;
        }
        Self::new(min, voxel_size, dims)
    }

    /// Minimum corner (metres).
    pub fn min(&self) -> Point3<f64> {
        self.min
    }

    /// Maximum corner, `min + dims·h` (metres).
    pub fn max(&self) -> Point3<f64> {
        self.min + Vector3::from(self.dims.map(|d| d as f64)) * self.voxel_size
    }

    /// Voxel edge length `h` (metres).
    pub fn voxel_size(&self) -> f64 {
        self.voxel_size
    }

    /// Voxels along x, y and z.
    pub fn dims(&self) -> [usize; 3] {
        self.dims
    }

    /// Number of voxels.
    pub fn len(&self) -> usize {
        self.dims.iter().product()
    }

    /// Always false: a grid has at least one voxel.
    pub fn is_empty(&self) -> bool {
        false
    }

    /// Linear (C order) index of voxel `(i, j, k)`, or `None` outside the
    /// grid (for voxels that come from a caller: [`Grid::index`] does not
    /// check in release builds).
    pub fn checked_index(&self, v: [usize; 3]) -> Option<usize> {
        (0..3).all(|a| v[a] < self.dims[a]).then(|| self.index(v))
    }

    /// The index of a voxel a caller named, or a panic naming it.
    #[track_caller]
    pub(crate) fn index_of_named(&self, v: [usize; 3]) -> usize {
        self.checked_index(v).unwrap_or_else(|| panic!("voxel {v:?} is outside the grid of {:?} voxels", self.dims))
    }

    /// Linear (C order) index of voxel `(i, j, k)`. The voxel must be in
    /// the grid; that is checked in debug builds only (see
    /// [`Grid::checked_index`]).
    #[inline]
    pub fn index(&self, v: [usize; 3]) -> usize {
        debug_assert!((0..3).all(|a| v[a] < self.dims[a]));
        (v[0] * self.dims[1] + v[1]) * self.dims[2] + v[2]
    }

    /// Voxel `(i, j, k)` of a linear index.
    #[inline]
    pub fn coords(&self, index: usize) -> [usize; 3] {
        let [_, ny, nz] = self.dims;
        [index / (ny * nz), (index / nz) % ny, index % nz]
    }

    /// Centre of voxel `(i, j, k)` (metres).
    #[inline]
    pub fn voxel_center(&self, v: [usize; 3]) -> Point3<f64> {
        self.min + Vector3::new(v[0] as f64 + 0.5, v[1] as f64 + 0.5, v[2] as f64 + 0.5) * self.voxel_size
    }

    /// The voxel a point falls in; `None` for points outside `[min, max)` or
    /// with a NaN or infinite coordinate.
    #[inline]
    pub fn voxel_of(&self, p: &Point3<f64>) -> Option<[usize; 3]> {
        let mut v = [0usize; 3];
        for a in 0..3 {
            let u = ((p[a] - self.min[a]) / self.voxel_size).floor();
            // NaN fails both comparisons.
            if !(u >= 0.0 && u < self.dims[a] as f64) {
                return None;
            }
            v[a] = u as usize;
        }
        Some(v)
    }

    /// The box of all voxels.
    pub fn full_box(&self) -> VoxelBox {
        VoxelBox { lo: [0; 3], hi: self.dims }
    }
}

/// A box of voxels `lo ≤ (i, j, k) < hi` (half-open, per axis).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct VoxelBox {
    /// First voxel in the box.
    pub lo: [usize; 3],
    /// One past the last voxel, per axis.
    pub hi: [usize; 3],
}

impl VoxelBox {
    /// The box holding the single voxel `v`.
    pub fn voxel(v: [usize; 3]) -> Self {
        Self { lo: v, hi: v.map(|x| x + 1) }
    }

    /// Grow to hold voxel `v`.
    pub fn include(&mut self, v: [usize; 3]) {
        for (a, &x) in v.iter().enumerate() {
            self.lo[a] = self.lo[a].min(x);
            self.hi[a] = self.hi[a].max(x + 1);
        }
    }

    /// Grown by `r` voxels on every side, clipped to `dims`.
    pub fn dilate(&self, r: usize, dims: [usize; 3]) -> Self {
        Self {
            lo: self.lo.map(|x| x.saturating_sub(r)),
            hi: std::array::from_fn(|a| self.hi[a].saturating_add(r).min(dims[a])),
        }
    }

    /// Voxels along each axis.
    pub fn size(&self) -> [usize; 3] {
        std::array::from_fn(|a| self.hi[a].saturating_sub(self.lo[a]))
    }

    /// Number of voxels in the box.
    pub fn len(&self) -> usize {
        self.size().iter().product()
    }

    /// True when the box holds no voxel.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn from_bounds_counts_voxels_without_float_creep() {
        let g = Grid::from_bounds(Point3::new(0.0, -0.3, -0.05), Point3::new(0.8, 0.3, 0.35), 0.005).unwrap();
        assert_eq!(g.dims(), [160, 120, 80]);
        assert!((g.max() - Point3::new(0.8, 0.3, 0.35)).norm() < 1e-12);
    }

    #[test]
    fn voxel_of_and_center_agree() {
        let g = Grid::new(Point3::new(-1.0, 0.5, 2.0), 0.1, [4, 5, 6]).unwrap();
        for i in 0..g.len() {
            let v = g.coords(i);
            assert_eq!(g.index(v), i);
            assert_eq!(g.voxel_of(&g.voxel_center(v)), Some(v));
        }
        assert_eq!(g.voxel_of(&Point3::new(-1.0, 0.5, 2.0)), Some([0, 0, 0]));
        assert_eq!(g.voxel_of(&g.max()), None, "max corner is outside (half-open)");
        assert_eq!(g.voxel_of(&Point3::new(f64::NAN, 0.6, 2.1)), None);
        assert_eq!(g.voxel_of(&Point3::new(-1.0 - 1e-12, 0.6, 2.1)), None);
    }

    #[test]
    fn a_voxel_past_one_axis_is_outside_not_the_next_row() {
        let g = Grid::new(Point3::origin(), 0.1, [10, 8, 6]).unwrap();
        assert_eq!(g.checked_index([0, 8, 0]), None, "index() would give voxel [1, 0, 0]'s");
        assert_eq!(g.checked_index([9, 7, 5]), Some(g.len() - 1));
        let sdf = crate::Sdf::new(g, 0.05).unwrap();
        let caught = std::panic::catch_unwind(|| sdf.is_occupied([0, 8, 0]));
        assert!(caught.is_err(), "an accessor must not read another voxel");
    }

    #[test]
    fn bad_grids_are_errors() {
        let o = Point3::origin();
        assert!(matches!(Grid::new(o, 0.0, [1, 1, 1]), Err(Error::InvalidVoxelSize(_))));
        assert!(matches!(Grid::new(o, f64::NAN, [1, 1, 1]), Err(Error::InvalidVoxelSize(_))));
        assert!(matches!(Grid::new(o, 1.0, [1, 0, 1]), Err(Error::EmptyGrid(_))));
        assert!(matches!(Grid::new(o, 1.0, [1 << 20, 1 << 20, 1 << 20]), Err(Error::TooManyVoxels { .. })));
        // The count reported is the grid's (1e36 at 1e-12 m over 1 m³), not u128::MAX.
        match Grid::from_bounds(o, Point3::new(1.0, 1.0, 1.0), 1e-12) {
            Err(Error::TooManyVoxels { voxels, .. }) => assert!((voxels as f64 / 1e36 - 1.0).abs() < 1e-6, "{voxels}"),
            other => panic!("{other:?}"),
        }
        assert!(matches!(Grid::from_bounds(o, Point3::new(1.0, 0.0, 1.0), 0.1), Err(Error::InvalidBounds { .. })));
        assert!(matches!(
            Grid::from_bounds(o, Point3::new(1.0, f64::INFINITY, 1.0), 0.1),
            Err(Error::InvalidBounds { .. })
        ));
    }
}
