//! The distance transform and fill modes against exhaustive references.
#![allow(clippy::unwrap_used)]

mod common;

use common::*;
use jpp_sdf::{Fill, Sdf};
use nalgebra::Point3;
use proptest::prelude::*;

fn check(grid: jpp_sdf::Grid, fr: &[[f64; 3]], trunc_vox: f64, fill: Fill) -> Result<(), TestCaseError> {
    let points = place(&grid, fr);
    let truncation = trunc_vox * grid.voxel_size();
    let (sdf, update) = Sdf::from_points(grid.clone(), truncation, &points, &fill).unwrap();
    let occ = reference_occupancy(&grid, &points, &fill);
    for (i, &o) in occ.iter().enumerate() {
        prop_assert_eq!(sdf.is_occupied(grid.coords(i)), o, "occupancy at {:?} ({})", grid.coords(i), fill.name());
    }
    prop_assert_eq!(update.points.used + update.points.outside, points.len());
    let want = brute_force_sdf(&grid, &occ, truncation);
    for (i, (&got, &want)) in sdf.distances().iter().zip(&want).enumerate() {
        prop_assert!(
            (got as f64 - want).abs() <= 1e-6 * (1.0 + want.abs()),
            "voxel {:?}: got {}, brute force {}",
            grid.coords(i),
            got,
            want
        );
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]

    #[test]
    fn surface_fill_matches_brute_force(grid in grid(), fr in fractions(30), t in 0.3f64..20.0) {
        check(grid, &fr, t, Fill::Surface)?;
    }

    #[test]
    fn dense_clouds_match_brute_force(grid in grid(), fr in fractions(400), t in 0.3f64..20.0) {
        // Many points: large occupied regions, so inside distances matter.
        check(grid, &fr, t, Fill::Surface)?;
    }

    #[test]
    fn support_fill_matches_reference(grid in grid(), fr in fractions(20), t in 0.5f64..8.0, tz in -0.2f64..1.2) {
        let z = grid.min().z + tz * (grid.max().z - grid.min().z);
        check(grid, &fr, t, Fill::Support { table_z: z })?;
    }

    #[test]
    fn occlusion_fill_matches_reference(
        grid in grid(), fr in fractions(12), t in 0.5f64..8.0,
        cam in [-2.0f64..3.0, -2.0f64..3.0, -2.0f64..3.0], thick in 0.0f64..0.5,
    ) {
        let camera = Point3::new(cam[0], cam[1], cam[2]);
        check(grid, &fr, t, Fill::Occlusion { camera, thickness: thick })?;
    }

    #[test]
    fn tabletop_fill_matches_reference(
        grid in grid(), fr in fractions(12), t in 0.5f64..8.0,
        cam in [-2.0f64..3.0, -2.0f64..3.0, -2.0f64..3.0], thick in 0.0f64..0.5, tz in -0.2f64..1.2,
    ) {
        let camera = Point3::new(cam[0], cam[1], cam[2]);
        let table_z = grid.min().z + tz * (grid.max().z - grid.min().z);
        check(grid, &fr, t, Fill::Tabletop { camera, thickness: thick, table_z })?;
    }
}
