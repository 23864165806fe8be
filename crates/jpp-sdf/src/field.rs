//! A sampled distance field with gradients, and trilinear queries.

use nalgebra::{Point3, Vector3};
use rayon::prelude::*;

use crate::grid::{Grid, VoxelBox};
use crate::{Error, Result, ToPoint3};

/// Distance and gradient at a point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sample {
    /// Signed distance (metres): positive outside, negative inside, clamped
    /// to ± truncation.
    pub distance: f64,
    /// Gradient of the distance (dimensionless, about unit length where the
    /// field is neither clamped nor at a crease).
    pub gradient: Vector3<f64>,
}

impl Sample {
    /// What a query at a NaN or infinite point returns.
    pub const NAN: Sample = Sample { distance: f64::NAN, gradient: Vector3::new(f64::NAN, f64::NAN, f64::NAN) };
}

/// Which gradient a query returns.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Gradient {
    /// The voxels' finite-difference gradients, blended trilinearly as the
    /// distance is: continuous across voxel faces, and within O(h) of the
    /// slope of the interpolated distance (what [`DistanceField::sample`]
    /// returns).
    #[default]
    Blended,
    /// The derivative of the interpolated distance itself, exact for the
    /// value returned (central differences of the distance reproduce it
    /// inside a voxel cell). It jumps where a query crosses a cell face.
    Slope,
}

/// The eight voxel centres around a query and its place among them.
struct Cell {
    /// Index of the corner with the lowest indices.
    first: usize,
    /// Index strides per axis (0 along an axis one voxel thick).
    stride: [usize; 3],
    /// Position in the cell per axis, 0 to 1.
    frac: [f64; 3],
    /// How far the query lies beyond the box of voxel centres, per axis (metres).
    excess: [f64; 3],
}

impl Cell {
    /// The corner cells in (x, y, z) bit order: `[4x + 2y + z]`.
    #[inline]
    fn corners(&self, cells: &[[f32; 4]]) -> [[f32; 4]; 8] {
        let ([sx, sy, sz], i) = (self.stride, self.first);
        let (x, y, xy) = (i + sx, i + sy, i + sx + sy);
        [cells[i], cells[i + sz], cells[y], cells[y + sz], cells[x], cells[x + sz], cells[xy], cells[xy + sz]]
    }
}

/// Signed distances on a grid with their gradients, queried by trilinear
/// interpolation.
///
/// Gradients are central differences of the voxel distances (one-sided on
/// the grid's faces, 0 along an axis one voxel thick), as in the paper
/// (Sec. IV-C). A query interpolates distance and gradient trilinearly
/// between the eight nearest voxel centres; the returned gradient is thus
/// the interpolated finite-difference gradient, which differs from the
/// derivative of the interpolated distance by O(h) and, unlike it, is
/// continuous across voxel faces. [`sample_with`](Self::sample_with) and
/// [`Gradient::Slope`] give that derivative instead.
///
/// **Outside the grid.** The field is defined on the box spanned by voxel
/// centres. A point `p` beyond it is projected to the nearest point `c` of
/// that box and gets `d(p) = min(T, d(c) + |p − c|)` with its exact gradient
/// (the gradient at `c` along unclamped axes plus `(p − c)/|p − c|`): the
/// world outside the grid is taken to be free, the value is continuous, and
/// it never claims more clearance than the truncation. Size grids to cover
/// the workspace; the planner reports points that left the grid.
///
/// **Non-finite points** give [`Sample::NAN`].
#[derive(Clone, Debug)]
pub struct DistanceField {
    grid: Grid,
    truncation: f64,
    /// Per voxel: distance, then gradient x, y, z (one cache line holds four voxels).
    cells: Vec<[f32; 4]>,
}

impl DistanceField {
    /// A field from voxel distances in C order (metres), e.g. one read back
    /// from a `jpp sdf` file. Values are clamped to `± truncation`; a NaN
    /// is an error (it would read as "far from everything" nowhere).
    pub fn from_distances(grid: Grid, truncation: f64, distances: &[f32]) -> Result<Self> {
        if !(truncation.is_finite() && truncation > 0.0 && truncation <= f64::from(f32::MAX)) {
            return Err(Error::InvalidTruncation(truncation));
        }
        if let Some(i) = distances.iter().position(|d| d.is_nan()) {
            return Err(Error::NanDistance { index: i });
        }
        if distances.len() != grid.len() {
            return Err(Error::LengthMismatch { what: "distances", expected: grid.len(), got: distances.len() });
        }
        // The cells and the clamped copy.
        crate::sdf::probe_memory(grid.len(), std::mem::size_of::<[f32; 4]>() + 4)?;
        let t = truncation as f32;
        let dist: Vec<f32> = distances.iter().map(|d| d.clamp(-t, t)).collect();
        let mut field = Self { cells: vec![[0.0; 4]; grid.len()], grid, truncation };
        let all = field.grid.full_box();
        field.update(&dist, all);
        Ok(field)
    }

    /// A field at `+truncation` everywhere, as for an empty scene.
    pub(crate) fn free(grid: Grid, truncation: f64) -> Self {
        Self { cells: vec![[truncation as f32, 0.0, 0.0, 0.0]; grid.len()], grid, truncation }
    }

    /// Zeroed cells, to be filled by [`update`](Self::update) over the whole
    /// grid (zeroed memory is handed out lazily, so nothing is written twice).
    pub(crate) fn zeroed(grid: Grid, truncation: f64) -> Self {
        Self { cells: vec![[0.0; 4]; grid.len()], grid, truncation }
    }

    /// The grid.
    pub fn grid(&self) -> &Grid {
        &self.grid
    }

    /// The truncation distance `T` (metres).
    pub fn truncation(&self) -> f64 {
        self.truncation
    }

    /// Distance stored at voxel `(i, j, k)` (metres).
    ///
    /// # Panics
    /// If the voxel is outside the grid, as a slice index would.
    #[track_caller]
    pub fn voxel_distance(&self, v: [usize; 3]) -> f32 {
        self.cells[self.grid.index_of_named(v)][0]
    }

    /// Finite-difference gradient stored at voxel `(i, j, k)`.
    ///
    /// # Panics
    /// If the voxel is outside the grid, as a slice index would.
    #[track_caller]
    pub fn voxel_gradient(&self, v: [usize; 3]) -> Vector3<f32> {
        let c = self.cells[self.grid.index_of_named(v)];
        Vector3::new(c[1], c[2], c[3])
    }

    /// Copies `dist` into the cells of `region` and refreshes the gradients
    /// that depend on them (the region grown by one voxel).
    pub(crate) fn update(&mut self, dist: &[f32], region: VoxelBox) {
        let dims = self.grid.dims();
        let [nx, ny, nz] = dims;
        let g_box = region.dilate(1, dims);
        let inv_h = (1.0 / self.grid.voxel_size()) as f32;
        let slab = ny * nz;
        // Neighbours along an axis of length n, and the weight of their
        // difference: central inside, one-sided on the faces, 0 if n = 1.
        let span = move |i: usize, n: usize| -> (usize, usize, f32) {
            match (i, n) {
                (_, 1) => (0, 0, 0.0),
                (0, _) => (0, 1, inv_h),
                (i, n) if i == n - 1 => (n - 2, n - 1, inv_h),
                (i, _) => (i - 1, i + 1, 0.5 * inv_h),
            }
        };
        let (z_lo, z_hi) = (g_box.lo[2], g_box.hi[2]);
        self.cells[g_box.lo[0] * slab..g_box.hi[0] * slab].par_chunks_mut(slab).enumerate().for_each(|(xx, cells)| {
            let x = g_box.lo[0] + xx;
            let (x0, x1, wx) = span(x, nx);
            let row = |i: usize, j: usize| &dist[(i * ny + j) * nz..][..nz];
            for y in g_box.lo[1]..g_box.hi[1] {
                let (y0, y1, wy) = span(y, ny);
                let (d, dx0, dx1, dy0, dy1) = (row(x, y), row(x0, y), row(x1, y), row(x, y0), row(x, y1));
                let out = &mut cells[y * nz..][..nz];
                let cell = |z: usize, dz: f32| [d[z], (dx1[z] - dx0[z]) * wx, (dy1[z] - dy0[z]) * wy, dz];
                // Interior z: central differences, in a loop the compiler vectorises.
                let (zi_lo, zi_hi) = (z_lo.max(1), z_hi.min(nz.saturating_sub(1)));
                for z in zi_lo..zi_hi {
                    out[z] = cell(z, (d[z + 1] - d[z - 1]) * (0.5 * inv_h));
                }
                for z in (z_lo..z_hi).filter(|&z| z < zi_lo || z >= zi_hi) {
                    let (z0, z1, wz) = span(z, nz);
                    out[z] = cell(z, (d[z1] - d[z0]) * wz);
                }
            }
        });
    }

    /// Distance and gradient at `p` (see the type's docs for the rules),
    /// the gradient [`Gradient::Blended`].
    #[inline]
    pub fn sample(&self, p: &Point3<f64>) -> Sample {
        let Some(at) = self.locate(p) else {
            return Sample::NAN;
        };
        let frac = at.frac.map(|f| f as f32);
        let lerp = |a: [f32; 4], b: [f32; 4], t: f32| -> [f32; 4] { std::array::from_fn(|k| a[k] + (b[k] - a[k]) * t) };
        let c = at.corners(&self.cells);
        let c0 = lerp(lerp(c[0], c[1], frac[2]), lerp(c[2], c[3], frac[2]), frac[1]);
        let c1 = lerp(lerp(c[4], c[5], frac[2]), lerp(c[6], c[7], frac[2]), frac[1]);
        let v = lerp(c0, c1, frac[0]);
        self.beyond(&at, v[0] as f64, Vector3::new(v[1] as f64, v[2] as f64, v[3] as f64))
    }

    /// Distance and gradient at `p` with the gradient of the given kind.
    /// With [`Gradient::Slope`] the distance is interpolated in double
    /// precision from the same voxel values (it differs from
    /// [`sample`](Self::sample)'s single-precision blend by rounding only).
    #[inline]
    pub fn sample_with(&self, p: &Point3<f64>, gradient: Gradient) -> Sample {
        match gradient {
            Gradient::Blended => self.sample(p),
            Gradient::Slope => self.sample_slope(p),
        }
    }

    fn sample_slope(&self, p: &Point3<f64>) -> Sample {
        let Some(at) = self.locate(p) else {
            return Sample::NAN;
        };
        let [fx, fy, fz] = at.frac;
        let lerp = |a: f64, b: f64, t: f64| a + (b - a) * t;
        let d = at.corners(&self.cells).map(|c| c[0] as f64);
        // Corners in (x, y, z) bit order: d[4x + 2y + z].
        let z = |i: usize| lerp(d[i], d[i + 1], fz);
        let (e00, e01, e10, e11) = (z(0), z(2), z(4), z(6));
        let (x0, x1) = (lerp(e00, e01, fy), lerp(e10, e11, fy));
        let distance = lerp(x0, x1, fx);
        let dz = |i: usize| d[i + 1] - d[i];
        let slope = Vector3::new(
            x1 - x0,
            lerp(e01 - e00, e11 - e10, fx),
            lerp(lerp(dz(0), dz(2), fy), lerp(dz(4), dz(6), fy), fx),
        ) / self.grid.voxel_size();
        self.beyond(&at, distance, slope)
    }

    /// Where `p` falls among the voxel centres: `None` for a non-finite point.
    #[inline]
    fn locate(&self, p: &Point3<f64>) -> Option<Cell> {
        if !p.iter().all(|v| v.is_finite()) {
            return None;
        }
        let dims = self.grid.dims();
        let h = self.grid.voxel_size();
        let min = self.grid.min();
        let mut base = [0usize; 3];
        let mut frac = [0f64; 3];
        let mut excess = [0f64; 3];
        let mut stride = [dims[1] * dims[2], dims[2], 1];
        for a in 0..3 {
            let n = dims[a];
            // Continuous index with voxel centres at integers.
            let u = (p[a] - min[a]) / h - 0.5;
            let c = u.clamp(0.0, (n - 1) as f64);
            excess[a] = (u - c) * h;
            if n == 1 {
                stride[a] = 0;
            } else {
                let i0 = (c.floor() as usize).min(n - 2);
                base[a] = i0;
                frac[a] = c - i0 as f64;
            }
        }
        let first = (base[0] * dims[1] + base[1]) * dims[2] + base[2];
        Some(Cell { first, stride, frac, excess })
    }

    /// The rule beyond the grid applied to the value at the projected point.
    #[inline]
    fn beyond(&self, at: &Cell, mut distance: f64, mut gradient: Vector3<f64>) -> Sample {
        let e = Vector3::from(at.excess);
        if e != Vector3::zeros() {
            let len = e.norm();
            for a in 0..3 {
                if at.excess[a] != 0.0 {
                    gradient[a] = 0.0;
                }
            }
            distance += len;
            gradient += e / len;
            if distance >= self.truncation {
                distance = self.truncation;
                gradient = Vector3::zeros();
            }
        }
        Sample { distance, gradient }
    }

    /// Samples every point of `points` into `out` (same length), in parallel.
    pub fn sample_batch<P: ToPoint3>(&self, points: &[P], out: &mut [Sample]) -> Result<()> {
        self.sample_batch_with(points, out, Gradient::Blended)
    }

    /// [`sample_batch`](Self::sample_batch) with the gradient of the given kind.
    pub fn sample_batch_with<P: ToPoint3>(&self, points: &[P], out: &mut [Sample], gradient: Gradient) -> Result<()> {
        if points.len() != out.len() {
            return Err(Error::LengthMismatch { what: "out", expected: points.len(), got: out.len() });
        }
        // (The kind chosen once, outside the loop.)
        fn each<P: ToPoint3>(points: &[P], out: &mut [Sample], query: impl Fn(&Point3<f64>) -> Sample + Sync) {
            const CHUNK: usize = 4096;
            out.par_chunks_mut(CHUNK).zip(points.par_chunks(CHUNK)).for_each(|(o, p)| {
                for (o, p) in o.iter_mut().zip(p) {
                    *o = query(&p.to_point3());
                }
            });
        }
        match gradient {
            Gradient::Blended => each(points, out, |p| self.sample(p)),
            Gradient::Slope => each(points, out, |p| self.sample_slope(p)),
        }
        Ok(())
    }

    /// [`sample_batch`](Self::sample_batch) into a new vector.
    pub fn sample_all<P: ToPoint3>(&self, points: &[P]) -> Vec<Sample> {
        self.sample_all_with(points, Gradient::Blended)
    }

    /// [`sample_batch_with`](Self::sample_batch_with) into a new vector.
    pub fn sample_all_with<P: ToPoint3>(&self, points: &[P], gradient: Gradient) -> Vec<Sample> {
        let mut out = vec![Sample::NAN; points.len()];
        // Lengths match by construction.
        let _ = self.sample_batch_with(points, &mut out, gradient);
        out
    }

    /// The voxel distances in C order (metres), e.g. to save them.
    pub fn distances(&self) -> Vec<f32> {
        self.cells.iter().map(|c| c[0]).collect()
    }
}
