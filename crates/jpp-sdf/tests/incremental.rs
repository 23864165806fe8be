//! Incremental updates give exactly what a full rebuild gives.
#![allow(clippy::unwrap_used)]

mod common;

use common::*;
use jpp_sdf::{Error, Fill, Grid, Sdf};
use nalgebra::Point3;
use proptest::prelude::*;

fn fill_strategy() -> impl Strategy<Value = u8> {
    0u8..4
}

fn make_fill(kind: u8, grid: &Grid) -> Fill {
    match kind {
        0 => Fill::Surface,
        1 => Fill::Support { table_z: grid.min().z + 0.3 * (grid.max().z - grid.min().z) },
        2 => Fill::Occlusion { camera: grid.min() - (grid.max() - grid.min()), thickness: 3.0 * grid.voxel_size() },
        _ => Fill::Tabletop {
            camera: grid.min() - (grid.max() - grid.min()),
            thickness: 3.0 * grid.voxel_size(),
            table_z: grid.min().z + 0.3 * (grid.max().z - grid.min().z),
        },
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(120))]

    #[test]
    fn random_add_remove_sequences_equal_a_rebuild(
        grid in grid(),
        clouds in prop::collection::vec((fractions(25), fill_strategy()), 1..6),
        ops in prop::collection::vec((any::<bool>(), 0usize..6), 1..20),
        t in 0.5f64..6.0,
    ) {
        let truncation = t * grid.voxel_size();
        let clouds: Vec<(Vec<Point3<f64>>, Fill)> =
            clouds.iter().map(|(fr, k)| (place(&grid, fr), make_fill(*k, &grid))).collect();
        let mut sdf = Sdf::new(grid.clone(), truncation).unwrap();
        let mut present: Vec<usize> = Vec::new(); // a multiset of added clouds
        for (add, which) in ops {
            let which = which % clouds.len();
            let (pts, fill) = &clouds[which];
            if add {
                sdf.add_points(pts, fill).unwrap();
                present.push(which);
            } else if let Some(pos) = present.iter().position(|&c| c == which) {
                sdf.remove_points(pts, fill).unwrap();
                present.remove(pos);
            }
        }
        let mut rebuilt = Sdf::new(grid.clone(), truncation).unwrap();
        for &c in &present {
            rebuilt.add_points(&clouds[c].0, &clouds[c].1).unwrap();
        }
        assert_same_field(&sdf, &rebuilt);
        // And one batch of all present points per fill is the same again.
        let mut batched = Sdf::new(grid, truncation).unwrap();
        for kind in 0..4u8 {
            let pts: Vec<Point3<f64>> = present.iter().filter(|&&c| clouds[c].1 == make_fill(kind, batched.grid()))
                .flat_map(|&c| clouds[c].0.clone()).collect();
            let fill = make_fill(kind, batched.grid());
            batched.add_points(&pts, &fill).unwrap();
        }
        assert_same_field(&sdf, &batched);
    }

    #[test]
    fn from_points_equals_new_then_add_points(grid in grid(), fr in fractions(40), kind in fill_strategy(), t in 0.5f64..6.0) {
        let (pts, fill) = (place(&grid, &fr), make_fill(kind, &grid));
        let (built, up) = Sdf::from_points(grid.clone(), t * grid.voxel_size(), &pts, &fill).unwrap();
        let mut added = Sdf::new(grid.clone(), t * grid.voxel_size()).unwrap();
        let up2 = added.add_points(&pts, &fill).unwrap();
        assert_same_field(&built, &added);
        prop_assert_eq!((up.points, up.flipped), (up2.points, up2.flipped));
    }

    #[test]
    fn a_failed_removal_changes_nothing(grid in grid(), a in fractions(20), b in fractions(20)) {
        let (pa, pb) = (place(&grid, &a), place(&grid, &b));
        let (mut sdf, _) = Sdf::from_points(grid.clone(), 3.0 * grid.voxel_size(), &pa, &Fill::Surface).unwrap();
        let before = sdf.clone();
        let all: Vec<Point3<f64>> = pa.iter().chain(&pb).copied().collect();
        match sdf.remove_points(&all, &Fill::Surface) {
            // The field holds a's points only, once each: removing b's too
            // fails wherever one of b's lands in the grid, and only then.
            Err(Error::NotPresent { .. }) => {
                assert_same_field(&sdf, &before);
                prop_assert!(pb.iter().any(|p| grid.voxel_of(p).is_some()));
            }
            Ok(_) => {
                prop_assert!(pb.iter().all(|p| grid.voxel_of(p).is_none()));
                // Then a's points are all gone: the empty field.
                assert_same_field(&sdf, &Sdf::new(grid.clone(), 3.0 * grid.voxel_size()).unwrap());
            }
            Err(e) => prop_assert!(false, "unexpected error {e}"),
        }
    }
}

#[test]
fn an_update_recomputes_only_the_neighbourhood() {
    let grid = Grid::new(Point3::origin(), 0.01, [60, 60, 60]).unwrap();
    let mut sdf = Sdf::new(grid, 0.03).unwrap();
    let up = sdf.add_points(&[[0.305, 0.305, 0.305]], &Fill::Surface).unwrap();
    assert_eq!(up.flipped, 1);
    // The flipped voxel grown by the reach of 3 voxels.
    let region = up.recomputed.unwrap();
    assert_eq!(region.size(), [7, 7, 7]);
    // Adding the same point again changes counts, not occupancy: nothing to recompute.
    let again = sdf.add_points(&[[0.301, 0.302, 0.309]], &Fill::Surface).unwrap();
    assert_eq!((again.flipped, again.recomputed), (0, None));
    assert_eq!(sdf.count([30, 30, 30]), 2);
}
