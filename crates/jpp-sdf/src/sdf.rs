//! The signed distance field of a scene, kept up to date as points come and go.

use std::sync::atomic::{AtomicU32, Ordering};

use rayon::prelude::*;

use crate::edt::{self, Truncation};
use crate::grid::{Grid, VoxelBox};
use crate::{DistanceField, Error, Fill, Result, ToPoint3};

/// The longest grid axis supported (squared voxel distances stay in `i32`).
pub const MAX_AXIS: usize = 16384;

/// Bytes an [`Sdf`] takes per voxel of its grid: the occupancy counts, the
/// distances, the queryable field's cells, and the distance transform's
/// scratch over the whole grid (a fill's contributions can add 4 more
/// while it is applied).
pub const BYTES_PER_VOXEL: usize = 28;

/// Refuses, as [`Error::OutOfMemory`], a field of `voxels` voxels of
/// `per_voxel` bytes that the allocator will not give: the whole of it is
/// asked for at once (and handed back untouched), so that a grid far
/// larger than the machine is an error rather than an abort of the process
/// halfway through the allocations. Where the system hands out memory it
/// does not have (Linux with `vm.overcommit_memory = 1`), or a cgroup's
/// limit is below what the kernel would hand out, nothing is refused, and
/// filling the field can still run out.
pub(crate) fn probe_memory(voxels: usize, per_voxel: usize) -> Result<()> {
    let bytes = voxels.saturating_mul(per_voxel);
    let mut probe: Vec<u8> = Vec::new();
    probe.try_reserve_exact(bytes).map_err(|_| Error::OutOfMemory { voxels, bytes })
}

/// What happened to the points given to [`Sdf::add_points`] or
/// [`Sdf::remove_points`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct PointStats {
    /// Points that fell in the grid and were used.
    pub used: usize,
    /// Points with a NaN or infinite coordinate, dropped.
    pub non_finite: usize,
    /// Finite points outside the grid, dropped.
    pub outside: usize,
}

impl PointStats {
    /// Points dropped for any reason.
    pub fn dropped(&self) -> usize {
        self.non_finite + self.outside
    }
}

/// The outcome of an update.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Update {
    /// How the input points were used.
    pub points: PointStats,
    /// Voxels that changed between free and occupied.
    pub flipped: usize,
    /// Voxels whose distance was recomputed (`None` when nothing flipped).
    pub recomputed: Option<VoxelBox>,
}

/// A signed Euclidean distance field built from point-cloud occupancy.
///
/// **Convention.** A free voxel holds the distance (metres) from its centre
/// to the nearest occupied voxel centre; an occupied voxel holds minus the
/// distance to the nearest free voxel centre. Values are clamped to
/// `± truncation`; with nothing occupied, every voxel holds `+truncation`
/// (and with everything occupied, `−truncation`). Distances are exact:
/// squared distances are integers in voxel units and never rounded.
///
/// **Occupancy** is a count per voxel of the point contributions that mark
/// it (each point's voxel and the voxels its [`Fill`] adds). Adding points
/// raises the counts, removing the same points with the same fill lowers
/// them, and a voxel is occupied while its count is positive. Updates are
/// therefore exactly additive: any sequence of adds and removes gives the
/// field a full rebuild from the remaining points would give, bit for bit.
/// Only the voxels within the truncation of those that flipped are
/// recomputed, which is what makes an update after placing one object cheap.
///
/// ```
/// use jpp_sdf::{Fill, Grid, Sdf};
/// use nalgebra::Point3;
///
/// let grid = Grid::from_bounds(Point3::new(0.0, 0.0, 0.0), Point3::new(0.2, 0.2, 0.2), 0.01)?;
/// let mut sdf = Sdf::new(grid, 0.1)?;
/// let update = sdf.add_points(&[[0.105, 0.105, 0.105], [f64::NAN, 0.0, 0.0]], &Fill::Surface)?;
/// assert_eq!((update.points.used, update.points.non_finite), (1, 1));
/// let s = sdf.field().sample(&Point3::new(0.105, 0.105, 0.155));
/// assert!((s.distance - 0.05).abs() < 1e-6);
/// assert!((s.gradient.z - 1.0).abs() < 1e-3);
/// # Ok::<(), jpp_sdf::Error>(())
/// ```
#[derive(Clone, Debug)]
pub struct Sdf {
    field: DistanceField,
    trunc: Truncation,
    counts: Vec<u32>,
    dist: Vec<f32>,
    scratch: edt::Scratch,
}

impl Sdf {
    /// An empty field (`+truncation` everywhere); `truncation` in metres.
    /// It takes about [`BYTES_PER_VOXEL`] bytes a voxel; a grid whose
    /// field the allocator will not give is [`Error::OutOfMemory`].
    pub fn new(grid: Grid, truncation: f64) -> Result<Self> {
        Self::check(&grid, truncation)?;
        let n = grid.len();
        Ok(Self {
            trunc: Truncation::new(&grid, truncation),
            counts: vec![0; n],
            dist: vec![truncation as f32; n],
            field: DistanceField::free(grid, truncation),
            scratch: edt::Scratch::default(),
        })
    }

    /// A field built from one cloud: the same as [`new`](Self::new) then
    /// [`add_points`](Self::add_points), computed over the whole grid at once.
    /// The update reports the whole grid as recomputed.
    pub fn from_points<P: ToPoint3>(grid: Grid, truncation: f64, points: &[P], fill: &Fill) -> Result<(Self, Update)> {
        Self::check(&grid, truncation)?;
        let n = grid.len();
        let all = grid.full_box();
        let mut sdf = Self {
            trunc: Truncation::new(&grid, truncation),
            counts: vec![0; n],
            dist: vec![0.0; n],
            field: DistanceField::zeroed(grid, truncation),
            scratch: edt::Scratch::default(),
        };
        let (contrib, points) = sdf.contributions(points, fill)?;
        let (flipped, _) = sdf.apply(&contrib, true)?;
        sdf.recompute(all);
        Ok((sdf, Update { points, flipped, recomputed: Some(all) }))
    }

    fn check(grid: &Grid, truncation: f64) -> Result<()> {
        // (Stored as f32: a larger one would be +inf, and its gradients NaN.)
        if !(truncation.is_finite() && truncation > 0.0 && truncation <= f64::from(f32::MAX)) {
            return Err(Error::InvalidTruncation(truncation));
        }
        if let Some(axis) = (0..3).find(|&a| grid.dims()[a] > MAX_AXIS) {
            return Err(Error::AxisTooLong { axis, len: grid.dims()[axis], max: MAX_AXIS });
        }
        probe_memory(grid.len(), BYTES_PER_VOXEL)
    }

    /// The queryable field.
    pub fn field(&self) -> &DistanceField {
        &self.field
    }

    /// The grid.
    pub fn grid(&self) -> &Grid {
        self.field.grid()
    }

    /// Truncation distance (metres).
    pub fn truncation(&self) -> f64 {
        self.trunc.metres
    }

    /// Point contributions held by voxel `(i, j, k)`; occupied when > 0.
    ///
    /// # Panics
    /// If the voxel is outside the grid, as a slice index would (a voxel
    /// past the end of one axis would read another voxel otherwise).
    #[track_caller]
    pub fn count(&self, v: [usize; 3]) -> u32 {
        self.counts[self.grid().index_of_named(v)]
    }

    /// Whether voxel `(i, j, k)` is occupied.
    ///
    /// # Panics
    /// If the voxel is outside the grid.
    #[track_caller]
    pub fn is_occupied(&self, v: [usize; 3]) -> bool {
        self.count(v) > 0
    }

    /// Number of occupied voxels.
    pub fn occupied_voxels(&self) -> usize {
        self.counts.par_iter().filter(|&&c| c > 0).count()
    }

    /// Voxel distances in C order (metres).
    pub fn distances(&self) -> &[f32] {
        &self.dist
    }

    /// Adds a cloud (world frame, metres). NaN/inf points and points outside
    /// the grid are dropped and counted in the result.
    pub fn add_points<P: ToPoint3>(&mut self, points: &[P], fill: &Fill) -> Result<Update> {
        let (contrib, stats) = self.contributions(points, fill)?;
        let changed = self.apply(&contrib, true)?;
        Ok(self.refresh(stats, changed))
    }

    /// Removes a cloud added earlier with the same fill (or a subset of one:
    /// contributions are per point). If any voxel would fall below zero the
    /// call fails with [`Error::NotPresent`] and the field is unchanged.
    pub fn remove_points<P: ToPoint3>(&mut self, points: &[P], fill: &Fill) -> Result<Update> {
        let (contrib, stats) = self.contributions(points, fill)?;
        let changed = self.apply(&contrib, false)?;
        Ok(self.refresh(stats, changed))
    }

    /// `(voxel, multiplicity)` of the voxels the points mark (the fill of
    /// each distinct surface voxel traced once); a voxel may come more than
    /// once, each time with a share of its count.
    fn contributions<P: ToPoint3>(&self, points: &[P], fill: &Fill) -> Result<(Vec<(u32, u32)>, PointStats)> {
        fill.validate()?;
        let grid = self.grid();
        let (mut voxels, stats) = points
            .par_chunks(8192)
            .map(|chunk| {
                let mut voxels = Vec::with_capacity(chunk.len());
                let mut stats = PointStats::default();
                for p in chunk {
                    let p = p.to_point3();
                    if !p.iter().all(|v| v.is_finite()) {
                        stats.non_finite += 1;
                    } else if let Some(v) = grid.voxel_of(&p) {
                        voxels.push(grid.index(v) as u32);
                        stats.used += 1;
                    } else {
                        stats.outside += 1;
                    }
                }
                (voxels, stats)
            })
            .reduce(
                || (Vec::new(), PointStats::default()),
                |(mut va, sa), (vb, sb)| {
                    va.extend(vb);
                    let stats = PointStats {
                        used: sa.used + sb.used,
                        non_finite: sa.non_finite + sb.non_finite,
                        outside: sa.outside + sb.outside,
                    };
                    (va, stats)
                },
            );
        voxels.par_sort_unstable();
        let mut surface: Vec<(u32, u32)> = Vec::new();
        for v in voxels {
            match surface.last_mut() {
                Some((last, m)) if *last == v => *m += 1,
                _ => surface.push((v, 1)),
            }
        }
        if matches!(fill, Fill::Surface) {
            return Ok((surface, stats));
        }
        // A surface voxel's fill covers many voxels (a ray, the columns
        // under it), and its neighbours' cover the same ones. Where the
        // list of them all could take more memory than a count per voxel
        // of the grid (8 bytes an entry against 4 a voxel), they are added
        // up per voxel in a buffer of the grid's size instead, so that the
        // memory is bounded by the grid, not by the surface times the
        // fill's length (gigabytes, on a fine grid with a camera far up).
        // A total cannot wrap: a voxel gets at most each surface voxel's
        // count once, and those add up to the number of points (2^32 of
        // them would need 100 GB).
        let [nx, ny, nz] = grid.dims();
        let ray = match *fill {
            Fill::Occlusion { thickness, .. } | Fill::Tabletop { thickness, .. } => {
                // A ray's voxels: it steps one axis at a time, at most
                // `thickness` (and the voxel it ends in) along each.
                3.0 * ((thickness / grid.voxel_size()).ceil().min((nx + ny + nz) as f64) + 1.0)
            }
            Fill::Surface | Fill::Support { .. } => 0.0,
        };
        let column = if matches!(fill, Fill::Support { .. } | Fill::Tabletop { .. }) { nz as f64 } else { 0.0 };
        let per_voxel = 1.0 + ray + (1.0 + ray) * column;
        if surface.len() as f64 * per_voxel * 2.0 <= grid.len() as f64 {
            let contrib = surface
                .par_chunks(1024)
                .flat_map_iter(|chunk| {
                    let mut out = Vec::new();
                    let mut buf = Vec::new();
                    for &(v, m) in chunk {
                        buf.clear();
                        fill.voxels_of(grid, grid.coords(v as usize), &mut buf);
                        out.extend(buf.iter().map(|&w| (w, m)));
                    }
                    out
                })
                .collect();
            return Ok((contrib, stats));
        }
        let total: Vec<AtomicU32> = (0..grid.len()).map(|_| AtomicU32::new(0)).collect();
        surface.par_chunks(1024).for_each(|chunk| {
            let mut buf = Vec::new();
            for &(v, m) in chunk {
                buf.clear();
                fill.voxels_of(grid, grid.coords(v as usize), &mut buf);
                for &w in &buf {
                    total[w as usize].fetch_add(m, Ordering::Relaxed);
                }
            }
        });
        let contrib = total
            .par_iter()
            .enumerate()
            .filter_map(|(w, m)| {
                let m = m.load(Ordering::Relaxed);
                (m > 0).then_some((w as u32, m))
            })
            .collect();
        Ok((contrib, stats))
    }

    /// Applies contributions (`add` raises counts, otherwise lowers them) and
    /// returns the flipped voxels' box and count. All or nothing.
    fn apply(&mut self, contrib: &[(u32, u32)], add: bool) -> Result<(usize, Option<VoxelBox>)> {
        let mut flipped = 0;
        let mut bbox: Option<VoxelBox> = None;
        for (done, &(w, m)) in contrib.iter().enumerate() {
            let c = self.counts[w as usize];
            let next = if add { c.checked_add(m) } else { c.checked_sub(m) };
            let Some(next) = next else {
                self.undo(&contrib[..done], add);
                let voxel = self.grid().coords(w as usize);
                return Err(if add {
                    Error::CountOverflow(voxel)
                } else {
                    Error::NotPresent { voxel, held: c, requested: m }
                });
            };
            self.counts[w as usize] = next;
            if (c == 0) != (next == 0) {
                flipped += 1;
                let v = self.grid().coords(w as usize);
                match bbox.as_mut() {
                    Some(b) => b.include(v),
                    None => bbox = Some(VoxelBox::voxel(v)),
                }
            }
        }
        Ok((flipped, bbox))
    }

    fn undo(&mut self, contrib: &[(u32, u32)], add: bool) {
        for &(w, m) in contrib {
            let c = &mut self.counts[w as usize];
            // These exact changes were just applied, so they cannot overflow.
            *c = if add { c.wrapping_sub(m) } else { c.wrapping_add(m) };
        }
    }

    /// Distances and gradients of the voxels in `out`, from the counts.
    fn recompute(&mut self, out: VoxelBox) {
        edt::recompute(self.field.grid(), self.trunc, &self.counts, &mut self.dist, out, &mut self.scratch);
        self.field.update(&self.dist, out);
    }

    /// Recomputes distances around the flipped voxels.
    fn refresh(&mut self, points: PointStats, (flipped, bbox): (usize, Option<VoxelBox>)) -> Update {
        let recomputed = bbox.map(|b| {
            let out = b.dilate(self.trunc.reach, self.grid().dims());
            self.recompute(out);
            out
        });
        Update { points, flipped, recomputed }
    }
}

#[cfg(test)]
mod memory_tests {
    use super::*;

    #[test]
    fn a_footprint_no_allocator_gives_is_refused_everywhere() {
        // More than isize::MAX bytes: refused on every machine, whatever
        // its memory (the 1600³ grid of tests/bad_input.rs depends on it).
        let voxels = usize::MAX / 16;
        assert_eq!(probe_memory(voxels, BYTES_PER_VOXEL), Err(Error::OutOfMemory { voxels, bytes: usize::MAX }));
        assert_eq!(probe_memory(1000, BYTES_PER_VOXEL), Ok(()));
    }
}
