//! Shared generators and brute-force references for the integration tests.
#![allow(dead_code)]

use jpp_sdf::{Fill, Grid, Sdf};
use nalgebra::{Point3, Vector3};
use proptest::prelude::*;

/// A small grid with a random origin, voxel size and shape.
pub fn grid() -> impl Strategy<Value = Grid> {
    (1usize..12, 1usize..12, 1usize..12, 0.01f64..0.1, -1.0f64..1.0)
        .prop_map(|(nx, ny, nz, h, o)| Grid::new(Point3::new(o, -o, 0.5 * o), h, [nx, ny, nz]).unwrap())
}

/// Points as fractions of the grid box, mapped in by [`place`]; a margin of
/// 10 % on each side puts some outside.
pub fn fractions(max: usize) -> impl Strategy<Value = Vec<[f64; 3]>> {
    prop::collection::vec([-0.1f64..1.1, -0.1f64..1.1, -0.1f64..1.1], 0..max)
}

/// Fractions of the grid box to world points.
pub fn place(grid: &Grid, fr: &[[f64; 3]]) -> Vec<Point3<f64>> {
    let (min, max) = (grid.min(), grid.max());
    fr.iter().map(|f| Point3::from(min.coords + (max - min).component_mul(&Vector3::from(*f)))).collect()
}

/// Occupancy by definition: the voxels holding points, then their fill,
/// checked voxel by voxel with independent geometry (segment–box slab test
/// for occlusion, the column rule for support, both for tabletop).
pub fn reference_occupancy(grid: &Grid, points: &[Point3<f64>], fill: &Fill) -> Vec<bool> {
    let mut occ = vec![false; grid.len()];
    let surface: Vec<[usize; 3]> = points.iter().filter_map(|p| grid.voxel_of(p)).collect();
    for &s in &surface {
        occ[grid.index(s)] = true;
        match *fill {
            Fill::Surface => {}
            Fill::Support { table_z } => mark_column_below(grid, s, table_z, &mut occ),
            Fill::Occlusion { camera, thickness } => {
                for v in shadow(grid, s, camera, thickness) {
                    occ[grid.index(v)] = true;
                }
            }
            Fill::Tabletop { camera, thickness, table_z } => {
                // The shadow, and every voxel under a shadow voxel down to
                // the table's.
                for v in shadow(grid, s, camera, thickness) {
                    occ[grid.index(v)] = true;
                    mark_column_below(grid, v, table_z, &mut occ);
                }
            }
        }
    }
    occ
}

/// Marks the voxels under `v` in its column that are not below the voxel
/// holding the plane `z = table_z`.
fn mark_column_below(grid: &Grid, v: [usize; 3], table_z: f64, occ: &mut [bool]) {
    let k_table = ((table_z - grid.min().z) / grid.voxel_size()).floor();
    for k in 0..v[2] {
        if (k as f64) >= k_table {
            occ[grid.index([v[0], v[1], k])] = true;
        }
    }
}

/// The voxels whose boxes the segment from the centre of `s` to
/// `thickness` further along the camera's ray meets (slab test).
fn shadow(grid: &Grid, s: [usize; 3], camera: Point3<f64>, thickness: f64) -> Vec<[usize; 3]> {
    let h = grid.voxel_size();
    let c = grid.voxel_center(s);
    let d = (c - camera).normalize();
    let end = c + d * thickness;
    (0..grid.len())
        .map(|i| grid.coords(i))
        .filter(|v| {
            let lo = grid.min() + Vector3::from(v.map(|x| x as f64)) * h;
            segment_hits_box(&c, &end, &lo, &(lo + Vector3::repeat(h)))
        })
        .collect()
}

fn segment_hits_box(a: &Point3<f64>, b: &Point3<f64>, lo: &Point3<f64>, hi: &Point3<f64>) -> bool {
    let d = b - a;
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for k in 0..3 {
        if d[k].abs() < 1e-300 {
            if a[k] < lo[k] || a[k] > hi[k] {
                return false;
            }
        } else {
            let (ta, tb) = ((lo[k] - a[k]) / d[k], (hi[k] - a[k]) / d[k]);
            t0 = t0.max(ta.min(tb));
            t1 = t1.min(ta.max(tb));
        }
    }
    t0 <= t1
}

/// Signed distances by exhaustive search over voxel centres, clamped.
pub fn brute_force_sdf(grid: &Grid, occ: &[bool], truncation: f64) -> Vec<f64> {
    (0..grid.len())
        .map(|i| {
            let c = grid.voxel_center(grid.coords(i));
            let nearest = (0..grid.len())
                .filter(|&j| occ[j] != occ[i])
                .map(|j| (grid.voxel_center(grid.coords(j)) - c).norm())
                .fold(f64::INFINITY, f64::min)
                .min(truncation);
            if occ[i] { -nearest } else { nearest }
        })
        .collect()
}

/// Every stored value (distance and gradient) of two fields, bit for bit.
pub fn assert_same_field(a: &Sdf, b: &Sdf) {
    assert_eq!(a.distances(), b.distances(), "distances differ");
    let grid = a.grid();
    for i in 0..grid.len() {
        let v = grid.coords(i);
        assert_eq!(a.count(v), b.count(v), "count at {v:?}");
        assert_eq!(a.field().voxel_gradient(v), b.field().voxel_gradient(v), "gradient at {v:?}");
        assert_eq!(a.field().voxel_distance(v), b.field().voxel_distance(v), "field distance at {v:?}");
    }
}
