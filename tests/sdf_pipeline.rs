//! End to end: cloud files in every supported layout → `jpp sdf` → .npy/.json
//! → the same field as jpp-sdf builds in memory, and as brute force says.
#![allow(clippy::unwrap_used)]

use std::path::PathBuf;

use jpp_e2e::{read_npy_f32, write_npy, write_ply};
use jpp_sdf::{Fill, Grid, Sdf};
use jpp_server::sdf_cmd::{FillArg, SdfArgs, SdfMeta, fill_of, run, unused_flags};
use nalgebra::Point3;

/// A small random-looking cloud (f32-exact coordinates) with a few points
/// outside the grid and one NaN.
fn cloud() -> Vec<[f64; 3]> {
    let mut pts: Vec<[f64; 3]> = (0..60)
        .map(|i| {
            let f = |a: f64| ((i as f64 * a).fract() * 0.5 - 0.05) as f32 as f64;
            [f(0.618_033_988_7), f(0.754_877_666_2), f(0.569_840_290_9)]
        })
        .collect();
    pts.push([f64::NAN, 0.1, 0.1]);
    pts
}

fn args(cloud: PathBuf, out: PathBuf, fill: FillArg) -> SdfArgs {
    SdfArgs {
        cloud,
        voxel_size: 0.05,
        min: [0.0, 0.0, 0.0],
        max: [0.4, 0.4, 0.4],
        fill,
        camera: Some([1.0, -0.5, 1.5]),
        thickness: Some(0.08),
        table_z: Some(0.12),
        truncation: 0.17,
        max_voxels: 1000,
        out,
        png: None,
        slice_z: None,
    }
}

#[test]
fn every_cloud_format_gives_the_in_memory_field_and_the_brute_force_distances() {
    let dir = tempfile::tempdir().unwrap();
    let pts = cloud();
    let mut files = Vec::new();
    for (enc, scalar) in [
        ("ascii", "float"),
        ("binary_little_endian", "float"),
        ("binary_little_endian", "double"),
        ("binary_big_endian", "float"),
    ] {
        if enc == "ascii" {
            // ASCII PLY has no NaN spelling that readers agree on; leave it out.
            let finite: Vec<[f64; 3]> = pts.iter().copied().filter(|p| p[0].is_finite()).collect();
            let path = dir.path().join(format!("{enc}_{scalar}.ply"));
            write_ply(&path, &finite, enc, scalar);
            files.push((path, 0));
        } else {
            let path = dir.path().join(format!("{enc}_{scalar}.ply"));
            write_ply(&path, &pts, enc, scalar);
            files.push((path, 1));
        }
    }
    for (f64_values, fortran) in [(false, false), (true, false), (false, true), (true, true)] {
        let path = dir.path().join(format!("c_{f64_values}_{fortran}.npy"));
        write_npy(&path, &pts, f64_values, fortran);
        files.push((path, 1));
    }

    for fill_arg in [FillArg::None, FillArg::Occlusion, FillArg::Support, FillArg::Tabletop] {
        let a = args(PathBuf::new(), PathBuf::new(), fill_arg);
        let fill = match fill_arg {
            FillArg::None => Fill::Surface,
            FillArg::Occlusion => {
                Fill::Occlusion { camera: Point3::from(a.camera.unwrap()), thickness: a.thickness.unwrap() }
            }
            FillArg::Support => Fill::Support { table_z: a.table_z.unwrap() },
            FillArg::Tabletop => Fill::Tabletop {
                camera: Point3::from(a.camera.unwrap()),
                thickness: a.thickness.unwrap(),
                table_z: a.table_z.unwrap(),
            },
        };
        let grid = Grid::from_bounds(Point3::from(a.min), Point3::from(a.max), a.voxel_size).unwrap();
        let points: Vec<Point3<f64>> = pts.iter().map(|&p| Point3::from(p)).collect();
        let (want, _) = Sdf::from_points(grid.clone(), a.truncation, &points, &fill).unwrap();

        // Independent check of the in-memory field: nearest opposite voxel centre by exhaustive search.
        for i in 0..grid.len() {
            let v = grid.coords(i);
            let occ = want.is_occupied(v);
            let nearest = (0..grid.len())
                .map(|j| grid.coords(j))
                .filter(|&u| want.is_occupied(u) != occ)
                .map(|u| (grid.voxel_center(u) - grid.voxel_center(v)).norm())
                .fold(a.truncation, f64::min);
            let brute = if occ { -nearest } else { nearest };
            assert!((want.distances()[i] as f64 - brute).abs() < 1e-6, "{fill_arg:?} voxel {v:?}");
        }

        for (path, nan_count) in &files {
            let out = dir.path().join(format!("{}_{fill_arg:?}.npy", path.file_stem().unwrap().to_string_lossy()));
            let mut a = args(path.clone(), out.clone(), fill_arg);
            a.png = Some(out.with_extension("png"));
            let report = run(&a).unwrap_or_else(|e| panic!("{}: {e:#}", path.display()));
            let (shape, values) = read_npy_f32(&out);
            assert_eq!(shape, vec![8, 8, 8]);
            assert_eq!(values, want.distances(), "{} with {fill_arg:?}", path.display());
            let mut meta: SdfMeta =
                serde_json::from_str(&std::fs::read_to_string(out.with_extension("json")).unwrap()).unwrap();
            // Timings aside (JSON need not round-trip every float bit), the sidecar says what run() did.
            assert!((meta.build_ms - report.meta.build_ms).abs() < 1e-9);
            meta.build_ms = report.meta.build_ms;
            assert_eq!(meta, report.meta);
            assert_eq!(meta.dropped_non_finite, *nan_count, "{}", path.display());
            assert!(meta.dropped_outside > 0);
            assert_eq!(meta.occupied_voxels, want.occupied_voxels());
            assert_eq!(meta.dims, [8, 8, 8]);
        }
    }
}

#[test]
fn a_fill_without_its_camera_or_table_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out.npy");
    for (fill, camera, table_z, says) in [
        (FillArg::Occlusion, None, Some(0.1), "--fill occlusion needs --camera"),
        (FillArg::Support, Some([1.0, 0.0, 1.0]), None, "--fill support needs --table-z"),
        (FillArg::Tabletop, None, Some(0.1), "--fill tabletop needs --camera"),
        (FillArg::Tabletop, Some([1.0, 0.0, 1.0]), None, "--fill tabletop needs --table-z"),
    ] {
        let a = SdfArgs { camera, table_z, ..args(dir.path().join("missing.ply"), out.clone(), fill) };
        let e = run(&a).unwrap_err().to_string();
        assert!(e.contains(says), "{fill:?}: {e}");
        assert!(!out.exists(), "nothing is written");
    }
}

#[test]
fn a_flag_the_fill_does_not_use_is_named_and_nothing_else_is() {
    let dir = tempfile::tempdir().unwrap();
    let a = |fill| args(dir.path().join("c.ply"), dir.path().join("o.npy"), fill);
    // `args` gives --camera, --thickness and --table-z.
    for (fill, ignored) in [
        (FillArg::None, &["--camera", "--thickness", "--table-z"][..]),
        (FillArg::Occlusion, &["--table-z"][..]),
        (FillArg::Support, &["--camera", "--thickness"][..]),
        (FillArg::Tabletop, &[][..]),
    ] {
        let w = unused_flags(&a(fill), &fill_of(&a(fill)).unwrap());
        assert_eq!(w.len(), ignored.len(), "{fill:?}: {w:?}");
        for (w, flag) in w.iter().zip(ignored) {
            assert!(w.starts_with(flag) && w.contains("ignore"), "{fill:?}: {w}");
        }
    }
    // Flags not given are not warned about.
    let bare = SdfArgs { camera: None, thickness: None, table_z: None, ..a(FillArg::None) };
    assert!(unused_flags(&bare, &fill_of(&bare).unwrap()).is_empty());
    // An ignored --table-z still places the PNG's slice, and says so.
    let png = SdfArgs { png: Some(dir.path().join("s.png")), ..a(FillArg::Occlusion) };
    let w = unused_flags(&png, &fill_of(&png).unwrap());
    assert!(w[0].contains("--png slice"), "{w:?}");
}
