//! Bad and degenerate input: clear results, no panics.
#![allow(clippy::unwrap_used)]

use jpp_sdf::{DistanceField, Error, Fill, Grid, Sample, Sdf};
use nalgebra::Point3;

fn grid() -> Grid {
    Grid::new(Point3::origin(), 0.01, [10, 8, 6]).unwrap()
}

#[test]
fn an_empty_cloud_is_free_space_at_the_truncation() {
    let (sdf, up) = Sdf::from_points(grid(), 0.05, &Vec::<[f32; 3]>::new(), &Fill::Surface).unwrap();
    assert!(sdf.distances().iter().all(|&d| d == 0.05));
    assert_eq!((up.flipped, up.recomputed), (0, Some(grid().full_box())));
    // Adding nothing to a field flips nothing and recomputes nothing.
    let mut sdf = sdf;
    let up = sdf.add_points(&Vec::<[f32; 3]>::new(), &Fill::Surface).unwrap();
    assert_eq!((up.flipped, up.recomputed), (0, None));
    let s = sdf.field().sample(&Point3::new(0.05, 0.04, 0.03));
    assert_eq!(s.distance, 0.05f32 as f64, "stored as f32");
    assert_eq!(s.gradient.norm(), 0.0);
}

#[test]
fn nan_inf_and_outside_points_are_dropped_and_counted() {
    let pts: Vec<[f32; 3]> = vec![
        [f32::NAN, 0.0, 0.0],
        [0.0, f32::INFINITY, 0.0],
        [0.0, 0.0, f32::NEG_INFINITY],
        [0.5, 0.5, 0.5],
        [-0.001, 0.01, 0.01],
        [0.015, 0.015, 0.015],
    ];
    let (sdf, up) = Sdf::from_points(grid(), 0.05, &pts, &Fill::Surface).unwrap();
    assert_eq!(up.points.non_finite, 3);
    assert_eq!(up.points.outside, 2);
    assert_eq!(up.points.used, 1);
    assert_eq!(sdf.occupied_voxels(), 1);
    assert!(sdf.is_occupied([1, 1, 1]));
    // A NaN-only cloud is valid input that marks nothing.
    let (nan_only, up) = Sdf::from_points(grid(), 0.05, &[[f64::NAN; 3]; 4], &Fill::Surface).unwrap();
    assert_eq!((up.points.non_finite, nan_only.occupied_voxels()), (4, 0));
}

#[test]
fn a_full_grid_is_solid_at_minus_the_truncation() {
    let g = grid();
    let pts: Vec<Point3<f64>> = (0..g.len()).map(|i| g.voxel_center(g.coords(i))).collect();
    let (sdf, _) = Sdf::from_points(g, 0.03, &pts, &Fill::Surface).unwrap();
    assert!(sdf.distances().iter().all(|&d| d == -0.03));
}

#[test]
fn invalid_parameters_are_errors() {
    assert_eq!(Sdf::new(grid(), 0.0).unwrap_err(), Error::InvalidTruncation(0.0));
    assert!(matches!(Sdf::new(grid(), f64::INFINITY), Err(Error::InvalidTruncation(_))));
    let long = Grid::new(Point3::origin(), 0.01, [20000, 1, 1]).unwrap();
    assert!(matches!(Sdf::new(long, 0.1), Err(Error::AxisTooLong { axis: 0, .. })));
    let mut sdf = Sdf::new(grid(), 0.05).unwrap();
    let bad = Fill::Occlusion { camera: Point3::new(0.0, f64::NAN, 0.0), thickness: 0.02 };
    assert!(matches!(sdf.add_points(&[[0.01f64; 3]], &bad), Err(Error::InvalidFill { .. })));
    assert_eq!(sdf.occupied_voxels(), 0, "a rejected update changes nothing");
    let mut out = vec![Sample::NAN; 2];
    assert!(matches!(
        sdf.field().sample_batch(&[[0.0f64; 3]], &mut out),
        Err(Error::LengthMismatch { expected: 1, got: 2, .. })
    ));
    assert!(matches!(DistanceField::from_distances(grid(), 0.1, &[0.0; 3]), Err(Error::LengthMismatch { .. })));
    // Stored as f32: a truncation past f32::MAX would be +inf (and every
    // gradient NaN); a NaN distance would pass the clamp.
    assert!(matches!(Sdf::new(grid(), 1e39), Err(Error::InvalidTruncation(_))));
    let mut nan = vec![0.0f32; grid().len()];
    nan[7] = f32::NAN;
    assert_eq!(DistanceField::from_distances(grid(), 0.1, &nan).unwrap_err(), Error::NanDistance { index: 7 });
    assert!(matches!(
        DistanceField::from_distances(grid(), 1e39, &vec![0.0; grid().len()]),
        Err(Error::InvalidTruncation(_))
    ));
}

#[test]
fn removing_what_was_never_added_is_an_error_that_changes_nothing() {
    let mut sdf = Sdf::new(grid(), 0.05).unwrap();
    sdf.add_points(&[[0.015f64, 0.015, 0.015]], &Fill::Surface).unwrap();
    let before = sdf.distances().to_vec();
    // Same point, but with a fill it was not added with: the fill voxels are missing.
    let fill = Fill::Support { table_z: 0.0 };
    let err = sdf.remove_points(&[[0.015f64, 0.015, 0.015]], &fill).unwrap_err();
    assert!(matches!(err, Error::NotPresent { held: 0, requested: 1, .. }), "{err}");
    assert_eq!(sdf.distances(), &before[..]);
    assert_eq!(sdf.count([1, 1, 1]), 1);
    // Removing it properly leaves an empty field.
    sdf.remove_points(&[[0.015f64, 0.015, 0.015]], &Fill::Surface).unwrap();
    assert!(sdf.distances().iter().all(|&d| d == 0.05));
}

/// Whether this machine's allocator refuses `bytes` in one piece: Linux
/// with heuristic overcommit (`vm.overcommit_memory` 0) refuses one larger
/// than its memory and swap, with strict accounting (2) one over the
/// commit limit; elsewhere, or with overcommit always on (1), it is not
/// known (and the test below must not allocate that much).
fn refuses(bytes: usize) -> bool {
    let read = |p: &str| std::fs::read_to_string(p).unwrap_or_default();
    let meminfo = read("/proc/meminfo");
    let kb = |key: &str| -> Option<usize> {
        let line = meminfo.lines().find(|l| l.starts_with(key))?;
        line.split_whitespace().nth(1)?.parse::<usize>().ok().map(|k| k * 1024)
    };
    match read("/proc/sys/vm/overcommit_memory").trim() {
        "0" => matches!((kb("MemTotal:"), kb("SwapTotal:")), (Some(m), Some(s)) if m + s < bytes),
        "2" => matches!(kb("CommitLimit:"), Some(c) if c < bytes),
        _ => false,
    }
}

/// Ignored by default: where /proc/meminfo shows a container's share but
/// the kernel judges by the host's memory, the probe passes and the field
/// really is filled, until the container's limit kills the test. Run it
/// with `--ignored` on a machine of your own.
#[test]
#[ignore = "depends on the machine's memory accounting; see its doc"]
fn a_grid_larger_than_the_machine_is_an_error_not_an_abort() {
    // 1600³ voxels (4.1e9, within MAX_VOXELS and MAX_AXIS): about 115 GB.
    let grid = Grid::new(Point3::origin(), 0.001, [1600, 1600, 1600]).unwrap();
    let bytes = grid.len() * jpp_sdf::BYTES_PER_VOXEL;
    if !refuses(bytes) {
        eprintln!("skipped: this machine's allocator may hand out {bytes} bytes it does not have");
        return;
    }
    for e in [Sdf::new(grid.clone(), 0.1).err(), Sdf::from_points(grid.clone(), 0.1, &[[0.5; 3]], &Fill::Surface).err()]
    {
        match e {
            Some(Error::OutOfMemory { voxels, bytes: b }) => {
                assert_eq!((voxels, b), (grid.len(), bytes));
                let msg = e.unwrap().to_string();
                assert!(msg.contains("coarsen the voxel size"), "{msg}");
            }
            other => panic!("expected OutOfMemory, got {other:?}"),
        }
    }
    // A grid the machine holds still builds.
    assert!(Sdf::new(Grid::new(Point3::origin(), 0.01, [100, 100, 100]).unwrap(), 0.1).is_ok());
}
