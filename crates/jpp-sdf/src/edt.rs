//! Exact signed Euclidean distance transform over a box of voxels.
//!
//! Squared distances are computed separably, one axis at a time, in integer
//! voxel units (so they are exact): along x by a two-sided scan of the
//! binary occupancy, along y and z by the lower envelope of parabolas of
//! Meijster, Roerdink & Hesselink ("A general algorithm for computing
//! distance transforms in linear time", 2000), the integer form of
//! Felzenszwalb & Huttenlocher's transform. It runs twice at once: on the
//! occupied set (distances of free voxels) and on the free set (distances of
//! occupied voxels).
//!
//! **Truncation makes updates local.** Squared distances are capped at
//! `M = ⌊(T/h)²⌋ + 1`, one more than any squared distance within the
//! truncation `T`. Capping an intermediate value never lowers a final value
//! that is ≤ T, and any final value ≥ M is clamped to T anyway, so the
//! result is exact. For the same reason a voxel's value depends only on
//! voxels within `r = ⌈T/h⌉` along every axis: to recompute an output box
//! exactly it is enough to read the box grown by `r`.

use rayon::prelude::*;

use crate::grid::{Grid, VoxelBox};

/// Parameters of the truncated transform, in voxel units.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Truncation {
    /// Truncation distance (metres).
    pub metres: f64,
    /// Reach `r = ⌈T/h⌉` in voxels.
    pub reach: usize,
    /// Cap on squared distances, `M`.
    pub cap: i64,
}

impl Truncation {
    pub fn new(grid: &Grid, metres: f64) -> Self {
        let dims = grid.dims();
        let t_vox = metres / grid.voxel_size();
        // No distance in the grid exceeds its diagonal: cap there too, so
        // huge truncations stay in integer range.
        let diag2 = dims.iter().map(|&n| (n as i64) * (n as i64)).sum::<i64>();
        let cap = if t_vox * t_vox >= diag2 as f64 { diag2 + 1 } else { (t_vox * t_vox).floor() as i64 + 1 };
        let max_dim = *dims.iter().max().unwrap_or(&1);
        let reach = if t_vox >= max_dim as f64 { max_dim } else { t_vox.ceil() as usize };
        Self { metres, reach, cap }
    }
}

/// Buffers of the separable passes, kept between updates so that an
/// incremental update does not pay for fresh pages.
#[derive(Clone, Debug, Default)]
pub(crate) struct Scratch {
    b1: Vec<[u16; 2]>,
}

/// Per-thread buffers of passes 2 and 3.
struct Slab {
    env: Envelope,
    lines: Vec<i64>,
    b2: Vec<[i32; 2]>,
    line: Vec<i64>,
    outside: Vec<i64>,
}

/// Recomputes the signed distance (metres) of every voxel in `out` from the
/// occupancy `counts` (occupied when > 0), writing into `dist`.
pub(crate) fn recompute(
    grid: &Grid,
    trunc: Truncation,
    counts: &[u32],
    dist: &mut [f32],
    out: VoxelBox,
    scratch: &mut Scratch,
) {
    if out.is_empty() {
        return;
    }
    let [nx, ny, nz] = grid.dims();
    let inp = out.dilate(trunc.reach, grid.dims());
    let [_, iy, iz] = inp.size();
    let [ox, oy, oz] = out.size();
    let cap = trunc.cap;
    let h = grid.voxel_size();
    let t = trunc.metres;
    debug_assert_eq!(counts.len(), nx * ny * nz);

    // Pass 1, along x: b1[y'][x''][z'] = (d_occupied, d_free) along x only,
    // for y' and z' in the input box and x'' in the output box.
    // 1D distances saturate at reach + 1: no feature within reach.
    // reach <= MAX_AXIS, so run lengths fit in u16.
    let run_cap = (trunc.reach + 1).min(u16::MAX as usize) as u16;
    // A run of run_cap means "no feature within reach": beyond truncation.
    let squared = |d: u16| if d >= run_cap { cap } else { (d as i64 * d as i64).min(cap) };
    reuse(&mut scratch.b1, iy * ox * iz);
    scratch.b1.par_chunks_mut(ox * iz).enumerate().for_each(|(yy, slab)| {
        let y = inp.lo[1] + yy;
        let mut run = vec![[run_cap; 2]; iz];
        // Forward sweep, over the input box so features before the output box count.
        for x in inp.lo[0]..out.hi[0] {
            let row = &counts[(x * ny + y) * nz + inp.lo[2]..][..iz];
            for (r, &c) in run.iter_mut().zip(row) {
                let occ = c > 0;
                r[0] = if occ { 0 } else { (r[0] + 1).min(run_cap) };
                r[1] = if occ { (r[1] + 1).min(run_cap) } else { 0 };
            }
            if x >= out.lo[0] {
                slab[(x - out.lo[0]) * iz..][..iz].copy_from_slice(&run);
            }
        }
        run.fill([run_cap; 2]);
        for x in (out.lo[0]..inp.hi[0]).rev() {
            let row = &counts[(x * ny + y) * nz + inp.lo[2]..][..iz];
            for (r, &c) in run.iter_mut().zip(row) {
                let occ = c > 0;
                r[0] = if occ { 0 } else { (r[0] + 1).min(run_cap) };
                r[1] = if occ { (r[1] + 1).min(run_cap) } else { 0 };
            }
            if x < out.hi[0] {
                let dst = &mut slab[(x - out.lo[0]) * iz..][..iz];
                for (d, r) in dst.iter_mut().zip(&run) {
                    *d = [d[0].min(r[0]), d[1].min(r[1])];
                }
            }
        }
    });

    // Passes 2 (along y) and 3 (along z), one x-slab at a time: the slab
    // between them, b2[y''][z'], stays in cache and the result goes
    // straight into the output voxels.
    let b1 = &scratch.b1;
    let slab_len = ny * nz;
    dist[out.lo[0] * slab_len..out.hi[0] * slab_len].par_chunks_mut(slab_len).enumerate().for_each_init(
        || Slab {
            env: Envelope::default(),
            lines: vec![0; 2 * iz * iy],
            b2: vec![[0; 2]; oy * iz],
            line: vec![0; iz],
            outside: vec![0; oz],
        },
        |Slab { env, lines, b2, line, outside }, (xx, dslab)| {
            let x = out.lo[0] + xx;
            // Gather the y-lines of this x into [channel][z'][y'].
            for yy in 0..iy {
                let row = &b1[(yy * ox + xx) * iz..][..iz];
                for (z, v) in row.iter().enumerate() {
                    lines[z * iy + yy] = squared(v[0]);
                    lines[(iz + z) * iy + yy] = squared(v[1]);
                }
            }
            let (lo, hi) = (out.lo[1] - inp.lo[1], out.hi[1] - inp.lo[1]);
            for ch in 0..2 {
                for z in 0..iz {
                    let g = &lines[(ch * iz + z) * iy..][..iy];
                    env.solve(g, lo, hi, cap);
                    for (yo, &v) in env.result.iter().enumerate() {
                        b2[yo * iz + z][ch] = v as i32;
                    }
                }
            }
            let (lo, hi) = (out.lo[2] - inp.lo[2], out.hi[2] - inp.lo[2]);
            for yy in 0..oy {
                let y = out.lo[1] + yy;
                let row = &b2[yy * iz..][..iz];
                let base = y * nz + out.lo[2];
                let crow = &counts[x * slab_len + base..][..oz];
                // The outside channel matters for free voxels, the inside one for occupied ones.
                let (any_free, any_occ) = (crow.contains(&0), crow.iter().any(|&c| c > 0));
                if any_free {
                    line.iter_mut().zip(row).for_each(|(l, v)| *l = v[0] as i64);
                    env.solve(line, lo, hi, cap);
                    outside.copy_from_slice(&env.result);
                }
                if any_occ {
                    line.iter_mut().zip(row).for_each(|(l, v)| *l = v[1] as i64);
                    env.solve(line, lo, hi, cap);
                }
                let drow = &mut dslab[base..base + oz];
                for (k, d) in drow.iter_mut().enumerate() {
                    *d = if crow[k] > 0 {
                        -signed_metres(env.result[k], cap, h, t)
                    } else {
                        signed_metres(outside[k], cap, h, t)
                    };
                }
            }
        },
    );
}

/// Makes `v` hold `n` elements, reusing its memory when it is big enough
/// (a fresh zeroed allocation is cheaper than clearing a small one).
fn reuse(v: &mut Vec<[u16; 2]>, n: usize) {
    if v.capacity() >= n {
        v.clear();
        v.resize(n, [0; 2]);
    } else {
        *v = vec![[0; 2]; n];
    }
}

/// `√g·h` clamped to the truncation; `g ≥ cap` means "beyond truncation".
#[inline]
fn signed_metres(g: i64, cap: i64, h: f64, t: f64) -> f32 {
    if g >= cap { t as f32 } else { ((g as f64).sqrt() * h).min(t) as f32 }
}

/// Scratch space for the 1D lower envelope of parabolas.
#[derive(Default)]
struct Envelope {
    /// Apex of each parabola on the envelope.
    s: Vec<usize>,
    /// First integer where each one is lowest.
    t: Vec<usize>,
    /// The envelope at the requested outputs.
    result: Vec<i64>,
}

impl Envelope {
    /// `result[u − lo] = min_i ((u − i)² + g[i])` for `u` in `lo..hi`
    /// (Meijster et al.'s second phase, for squared distances), with every
    /// result capped at `cap`.
    fn solve(&mut self, g: &[i64], lo: usize, hi: usize, cap: i64) {
        self.result.clear();
        // Fast paths: a line with a feature everywhere (all zero) or nowhere
        // within reach (all capped) is its own envelope. Most lines of a
        // scene are one or the other in one of the two channels.
        let (gmin, gmax) = g.iter().fold((i64::MAX, i64::MIN), |(a, b), &v| (a.min(v), b.max(v)));
        if gmax == 0 || gmin >= cap {
            self.result.resize(hi - lo, gmin.min(cap));
            return;
        }
        let m = g.len();
        let f = |x: usize, i: usize| {
            let d = x as i64 - i as i64;
            d * d + g[i]
        };
        // First integer at which the parabola at u is below the one at i < u.
        let sep = |i: usize, u: usize| {
            let (i2, u2) = ((i * i) as i64, (u * u) as i64);
            (u2 - i2 + g[u] - g[i]).div_euclid(2 * (u - i) as i64) + 1
        };
        self.s.resize(m, 0);
        self.t.resize(m, 0);
        let (s, t) = (&mut self.s[..m], &mut self.t[..m]);
        // The stack of parabolas on the envelope is s[..len], t[..len].
        s[0] = 0;
        t[0] = 0;
        let mut len = 1;
        for (u, &gu) in g.iter().enumerate().skip(1) {
            // A parabola whose apex is capped can never be strictly lowest
            // below the cap: skip it, which also keeps the stack short.
            if gu >= cap {
                continue;
            }
            while len > 0 && f(t[len - 1], s[len - 1]) > f(t[len - 1], u) {
                len -= 1;
            }
            if len == 0 {
                s[0] = u;
                t[0] = 0;
                len = 1;
            } else {
                let w = sep(s[len - 1], u);
                if w < m as i64 {
                    s[len] = u;
                    t[len] = w as usize;
                    len += 1;
                }
            }
        }
        self.result.resize(hi - lo, 0);
        let mut q = len - 1;
        for u in (lo..hi).rev() {
            while t[q] > u {
                q -= 1;
            }
            self.result[u - lo] = f(u, s[q]).min(cap);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn envelope_matches_brute_force(
            g in prop::collection::vec(prop_oneof![Just(0i64), 0i64..400, Just(300)], 1..40),
            a in 0usize..40, b in 0usize..40, cap in 1i64..500,
        ) {
            let g: Vec<i64> = g.iter().map(|&v| v.min(cap)).collect();
            let m = g.len();
            let (lo, hi) = (a.min(b) % m, (a.max(b) % m) + 1);
            let hi = hi.max(lo);
            let mut env = Envelope::default();
            env.solve(&g, lo, hi, cap);
            for u in lo..hi {
                let brute = (0..m).map(|i| { let d = u as i64 - i as i64; d * d + g[i] }).min().unwrap().min(cap);
                prop_assert_eq!(env.result[u - lo], brute);
            }
        }
    }
}
