//! The grasp model's inputs: object frame, voxel grid, configuration vector.
#![allow(clippy::unwrap_used)]

use jpp_core::Error;
use jpp_core::grasp::{CONFIG_DIM, GRID_SIDE, GraspConfig, ObjectFrame, VOXELS, VoxelGrid, voxelize};
use nalgebra::{Isometry3, Matrix2, Point3, Translation3, UnitQuaternion, Vector3};

/// Points on the surface of a box (a × b × c), rotated by `yaw`, centred at `c`.
fn box_cloud(size: [f64; 3], yaw: f64, centre: Vector3<f64>) -> Vec<Point3<f64>> {
    let x = Isometry3::from_parts(Translation3::from(centre), UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw));
    let mut v = Vec::new();
    let n = 12;
    for i in 0..=n {
        for j in 0..=n {
            let (u, w) = (i as f64 / n as f64 - 0.5, j as f64 / n as f64 - 0.5);
            for s in [-0.5, 0.5] {
                v.push(Point3::new(s * size[0], u * size[1], w * size[2]));
                v.push(Point3::new(u * size[0], s * size[1], w * size[2]));
                v.push(Point3::new(u * size[0], w * size[1], s * size[2]));
            }
        }
    }
    v.into_iter().map(|p| x * p).collect()
}

#[test]
fn the_frame_is_the_centroid_and_the_principal_axis_of_the_horizontal_spread() {
    let c = Vector3::new(0.4, -0.2, 0.1);
    for yaw in [0.3_f64, 1.2, -0.7, 2.9] {
        let pts = box_cloud([0.16, 0.06, 0.21], yaw, c);
        let f = ObjectFrame::from_cloud(&pts).unwrap();
        assert!((f.pose.translation.vector - c).norm() < 1e-9);
        // Independent reference: the eigenvector of the 2 × 2 covariance
        // with the larger eigenvalue (nalgebra's symmetric eigensolver).
        let mut cov = Matrix2::zeros();
        for p in &pts {
            let d = (p.coords - c).xy();
            cov += d * d.transpose();
        }
        let e = cov.symmetric_eigen();
        let k = if e.eigenvalues[0] > e.eigenvalues[1] { 0 } else { 1 };
        let axis = e.eigenvectors.column(k).into_owned();
        let x = f.pose.rotation * Vector3::x();
        assert!((x.xy().dot(&axis)).abs() > 1.0 - 1e-9, "yaw {yaw}");
        assert!(x.z.abs() < 1e-12 && (f.pose.rotation * Vector3::z() - Vector3::z()).norm() < 1e-12);
        assert!(x.x >= 0.0, "x points along world +x");
        assert!((f.extent - Vector3::new(0.16, 0.06, 0.21)).norm() < 1e-9, "{}", f.extent);
    }
}

#[test]
fn voxels_follow_the_object_not_the_world() {
    // Faces off the 1 cm cell boundaries, so that only rounding can move a point.
    let size = [0.123, 0.047, 0.183];
    let a = voxelize(&box_cloud(size, 0.4, Vector3::new(0.5, 0.1, 0.09))).unwrap();
    let b = voxelize(&box_cloud(size, 0.4 + 1.3, Vector3::new(-0.2, 0.6, 0.09))).unwrap();
    assert_eq!(a.occupancy.len(), VOXELS * VOXELS * VOXELS);
    let differ = a.occupancy.iter().zip(&b.occupancy).filter(|(x, y)| x != y).count();
    assert!(differ * 100 <= a.occupied(), "{differ} of {} occupied cells differ", a.occupied());
    assert!(a.occupied() > 100 && a.outside == 0);
    // The cell of O's origin is the centre cell; the layout is C order.
    let h = GRID_SIDE / VOXELS as f64;
    assert_eq!(VoxelGrid::cell(&Point3::new(0.001, 0.001, 0.001)), Some((16 * 32 + 16) * 32 + 16));
    assert_eq!(VoxelGrid::cell(&Point3::new(-0.16 + 0.5 * h, 0.0, 0.0)), Some((16 * 32) + 16));
    assert_eq!(VoxelGrid::cell(&Point3::new(0.0, 0.0, 0.17)), None);
}

#[test]
fn bad_clouds_are_clear_errors_and_nan_points_are_skipped() {
    let e = voxelize(&[]).unwrap_err();
    assert!(matches!(e, Error::InvalidInput(_)), "{e}");
    let mut pts = box_cloud([0.1, 0.1, 0.1], 0.0, Vector3::zeros());
    let good = voxelize(&pts).unwrap();
    pts.push(Point3::new(f64::NAN, 0.0, 0.0));
    pts.push(Point3::new(5.0, 0.0, 0.0));
    let v = voxelize(&pts).unwrap();
    assert_eq!(v.outside, 1);
    assert_eq!(v.inside, good.inside);
    let nan: Vec<Point3<f64>> = (0..50).map(|_| Point3::new(f64::NAN, 0.0, 0.0)).collect();
    assert!(voxelize(&nan).unwrap_err().to_string().contains("0 finite points"));
}

#[test]
fn configurations_round_trip_and_orthonormalise() {
    let f = ObjectFrame::from_cloud(&box_cloud([0.1, 0.05, 0.2], 0.8, Vector3::new(0.5, 0.0, 0.1))).unwrap();
    let palm_w = Isometry3::new(Vector3::new(0.55, 0.05, 0.3), Vector3::new(0.3, -2.0, 0.4));
    let g = GraspConfig::from_world(&f, &palm_w, 0.4);
    assert!((g.palm_world(&f).to_homogeneous() - palm_w.to_homogeneous()).norm() < 1e-12);
    let v = g.to_vector();
    assert_eq!(v.len(), CONFIG_DIM);
    let back = GraspConfig::from_vector(&v).unwrap();
    assert!((back.palm.to_homogeneous() - g.palm.to_homogeneous()).norm() < 1e-12);
    assert_eq!(back.preshape, 0.4);
    // A network's unnormalised, non-orthogonal axes: Gram–Schmidt keeps
    // the approach direction and gives a proper rotation.
    let mut w = v;
    for a in &mut w[3..6] {
        *a *= 2.5;
    }
    for k in 6..9 {
        w[k] += 0.3 * v[k - 3];
    }
    let g2 = GraspConfig::from_vector(&w).unwrap();
    let r = g2.palm.rotation.to_rotation_matrix();
    assert!((r.matrix().column(0) - g.palm.rotation.to_rotation_matrix().matrix().column(0)).norm() < 1e-12);
    // +z is the pinch axis w[6..9] with its part along the approach taken
    // out, written out here independently (a quaternion's matrix is a
    // rotation whatever it is, so its determinant would tell nothing).
    let (approach, pinch) = (Vector3::new(w[3], w[4], w[5]).normalize(), Vector3::new(w[6], w[7], w[8]));
    let across = (pinch - approach * approach.dot(&pinch)).normalize();
    assert!((r.matrix().column(2) - across).norm() < 1e-12, "{:?} against {across:?}", r.matrix().column(2));
    for bad in [
        vec![0.0; 9],
        {
            let mut b = v.to_vec();
            b[3..6].fill(0.0);
            b
        },
        {
            let mut b = v.to_vec();
            b[6..9].copy_from_slice(&v[3..6]);
            b
        },
        {
            let mut b = v.to_vec();
            b[0] = f64::NAN;
            b
        },
    ] {
        assert!(GraspConfig::from_vector(&bad).is_err());
    }
}
