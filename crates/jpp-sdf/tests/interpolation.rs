//! Trilinear queries: against a direct blend, exact fields and finite differences.
#![allow(clippy::unwrap_used)]

mod common;

use common::*;
use jpp_sdf::Grid;
use jpp_sdf::{DistanceField, Fill, Gradient, Sample, Sdf};
use nalgebra::{Point3, Vector3};
use proptest::prelude::*;

/// Independent trilinear blend: weights Π(1−f) / Π f over the 8 corners.
fn direct_blend(field: &DistanceField, p: &Point3<f64>) -> (f64, Vector3<f64>) {
    let g = field.grid();
    let h = g.voxel_size();
    let u = (p - g.min()) / h - Vector3::repeat(0.5);
    let i0 = u.map(|x| x.floor());
    let f = u - i0;
    let (mut d, mut grad) = (0.0, Vector3::zeros());
    for corner in 0..8 {
        let bit = |a: usize| (corner >> a) & 1;
        let w: f64 = (0..3).map(|a| if bit(a) == 1 { f[a] } else { 1.0 - f[a] }).product();
        let v = [0, 1, 2].map(|a| i0[a] as usize + bit(a));
        d += w * field.voxel_distance(v) as f64;
        grad += w * field.voxel_gradient(v).cast::<f64>();
    }
    (d, grad)
}

fn cloud_field(seed: u64) -> Sdf {
    let scene = jpp_sdf::synthetic::tabletop(seed, 4, 120, 90);
    let grid = Grid::from_bounds(scene.min, scene.max, 0.01).unwrap();
    Sdf::from_points(grid, 0.08, &scene.points, &Fill::Occlusion { camera: scene.camera, thickness: 0.03 }).unwrap().0
}

proptest! {
    #[test]
    fn trilinear_matches_the_direct_eight_corner_blend(seed in 0u64..4, fr in prop::collection::vec([0.02f64..0.98, 0.02f64..0.98, 0.02f64..0.98], 1..50)) {
        let sdf = cloud_field(seed);
        let g = sdf.grid().clone();
        // Interior points only: between the outermost voxel centres.
        let pts = place(&g, &fr);
        let samples = sdf.field().sample_all(&pts);
        for (p, s) in pts.iter().zip(&samples) {
            let (d, grad) = direct_blend(sdf.field(), p);
            prop_assert!((s.distance - d).abs() < 1e-6, "{} vs {}", s.distance, d);
            prop_assert!((s.gradient - grad).norm() < 1e-5, "{} vs {}", s.gradient, grad);
        }
    }

    #[test]
    fn linear_fields_are_reproduced_exactly(a in [-1.0f64..1.0, -1.0f64..1.0, -1.0f64..1.0], fr in fractions(30)) {
        // d(p) = a·(p − centre) is within ±T everywhere; central and one-sided
        // differences and trilinear interpolation are exact for it.
        let g = Grid::new(Point3::new(0.1, -0.2, 0.3), 0.02, [7, 5, 9]).unwrap();
        let a = Vector3::from(a);
        let centre = nalgebra::center(&g.min(), &g.max());
        let d = |p: &Point3<f64>| a.dot(&(p - centre));
        let values: Vec<f32> = (0..g.len()).map(|i| d(&g.voxel_center(g.coords(i))) as f32).collect();
        let field = DistanceField::from_distances(g.clone(), 10.0, &values).unwrap();
        for p in place(&g, &fr) {
            let s = field.sample(&p);
            // The centre box, and the projection rule beyond it.
            let lo = g.min() + Vector3::repeat(0.5 * g.voxel_size());
            let hi = g.max() - Vector3::repeat(0.5 * g.voxel_size());
            let c = Point3::from(p.coords.zip_zip_map(&lo.coords, &hi.coords, |x, l, h| x.clamp(l, h)));
            let e = p - c;
            let want = d(&c) + e.norm();
            prop_assert!((s.distance - want).abs() < 1e-5, "{} vs {}", s.distance, want);
            let mut grad = a;
            for k in 0..3 { if e[k] != 0.0 { grad[k] = 0.0; } }
            if e.norm() > 0.0 { grad += e / e.norm(); }
            prop_assert!((s.gradient - grad).norm() < 1e-4, "{} vs {}", s.gradient, grad);
            // The slope too: a linear field's interpolation is the field.
            let t = field.sample_with(&p, Gradient::Slope);
            prop_assert!((t.distance - want).abs() < 1e-5, "{} vs {}", t.distance, want);
            prop_assert!((t.gradient - grad).norm() < 1e-4, "{} vs {}", t.gradient, grad);
        }
    }

    #[test]
    fn gradient_matches_central_differences_of_a_quadratic_field(fr in prop::collection::vec([0usize..5, 0usize..3, 0usize..7], 1..30)) {
        // For a quadratic field, node gradients are exact and the trilinear
        // blend of a field linear per axis is exact, so at voxel corners
        // (midway between centres) the interpolated gradient equals the
        // derivative of the interpolated distance.
        let g = Grid::new(Point3::new(0.0, 0.0, 0.0), 0.05, [8, 6, 10]).unwrap();
        let q = |p: &Point3<f64>| 0.5 * (p.x - 0.1).powi(2) - 0.3 * (p.y - 0.2).powi(2) + 0.2 * p.z * p.z + 0.1 * p.x;
        let values: Vec<f32> = (0..g.len()).map(|i| q(&g.voxel_center(g.coords(i))) as f32).collect();
        let field = DistanceField::from_distances(g.clone(), 10.0, &values).unwrap();
        for v in fr {
            // Corner between voxels v and v + 1, away from the one-sided faces.
            let p = g.min() + Vector3::new(v[0] as f64 + 2.0, v[1] as f64 + 2.0, v[2] as f64 + 2.0) * g.voxel_size();
            let s = field.sample(&p);
            let fd = central_difference(&field, &p, 1e-4);
            prop_assert!((s.gradient - fd).norm() < 2e-3, "at {}: {} vs {}", p, s.gradient, fd);
        }
    }
}

proptest! {
    #[test]
    fn the_slope_is_the_derivative_of_the_interpolated_distance(seed in 0u64..4, fr in fractions(60)) {
        // A real field, inside the grid and beyond it (fractions −0.1 to 1.1).
        let sdf = cloud_field(seed);
        let (f, g) = (sdf.field(), sdf.grid());
        let h = g.voxel_size();
        let eps = 1e-7;
        for p in place(g, &fr) {
            // Central differences are the derivative only inside one cell
            // (and on one side of the beyond-the-grid projection's corners).
            let u = (p - g.min()) / h - Vector3::repeat(0.5);
            let in_one_cell = (0..3).all(|a| {
                let frac = u[a] - u[a].floor();
                let n = g.dims()[a] as f64;
                frac > 1e-4 && frac < 1.0 - 1e-4 && (u[a] < -1e-4 || u[a] > 1e-4) && (u[a] - (n - 1.0)).abs() > 1e-4
            });
            if !in_one_cell {
                continue;
            }
            let s = f.sample_with(&p, Gradient::Slope);
            // The same distance as the single-precision blend, to its rounding.
            prop_assert!((s.distance - f.sample(&p).distance).abs() < 1e-6, "{} vs {}", s.distance, f.sample(&p).distance);
            let fd = Vector3::from_fn(|a, _| {
                let mut e = Vector3::zeros();
                e[a] = eps;
                (f.sample_with(&(p + e), Gradient::Slope).distance - f.sample_with(&(p - e), Gradient::Slope).distance) / (2.0 * eps)
            });
            prop_assert!((s.gradient - fd).norm() < 1e-6 * (1.0 + fd.norm()), "at {}: {} vs {}", p, s.gradient, fd);
        }
    }
}

#[test]
fn the_slope_is_zero_where_the_field_is_flat_and_nan_at_a_nan_point() {
    let flat = Grid::new(Point3::origin(), 0.01, [10, 10, 10]).unwrap();
    let (free, _) = Sdf::from_points(flat, 0.05, &[[0.005, 0.005, 0.005]], &Fill::Surface).unwrap();
    let s = free.field().sample_with(&Point3::new(0.08, 0.08, 0.08), Gradient::Slope);
    assert_eq!((s.distance, s.gradient), (f64::from(0.05f32), Vector3::zeros()));
    assert!(free.field().sample_with(&Point3::new(f64::NAN, 0.0, 0.0), Gradient::Slope).distance.is_nan());
}

fn central_difference(field: &DistanceField, p: &Point3<f64>, eps: f64) -> Vector3<f64> {
    Vector3::from_fn(|a, _| {
        let mut e = Vector3::zeros();
        e[a] = eps;
        (field.sample(&(p + e)).distance - field.sample(&(p - e)).distance) / (2.0 * eps)
    })
}

#[test]
fn gradient_of_a_real_field_agrees_with_finite_differences_of_its_distance() {
    // A single occupied voxel: the field is the distance to its centre, a cone.
    // Away from the apex its interpolated gradient and the derivative of its
    // interpolated distance differ by O(h · curvature) = O(h / r).
    let g = Grid::new(Point3::origin(), 0.01, [40, 40, 40]).unwrap();
    let apex = Point3::new(0.195, 0.205, 0.2);
    let (sdf, _) = Sdf::from_points(g.clone(), 0.3, &[apex], &Fill::Surface).unwrap();
    let apex = g.voxel_center(g.voxel_of(&apex).unwrap());
    let mut worst: f64 = 0.0;
    let mut checked = 0;
    for i in 0..2000u64 {
        // A quasi-random point in the grid's interior (Weyl sequence).
        let f = [0.618_033_988_7, 0.754_877_666_2, 0.569_840_290_9].map(|a| (i as f64 * a).fract());
        let p = Point3::new(0.01 + 0.38 * f[0], 0.01 + 0.38 * f[1], 0.01 + 0.38 * f[2]);
        let r = (p - apex).norm();
        // Away from the apex, and inside the truncation (0.3 m) where the field is not flat.
        if !(0.05..0.25).contains(&r) {
            continue;
        }
        let s: Sample = sdf.field().sample(&p);
        let fd = central_difference(sdf.field(), &p, 2e-3);
        let tol = 2.0 * g.voxel_size() / r + 0.01;
        assert!((s.gradient - fd).norm() < tol, "at {p}, r = {r}: {} vs {}", s.gradient, fd);
        assert!((s.gradient - (p - apex) / r).norm() < tol, "not pointing away from the apex at {p}");
        // The slope of the interpolated cone is as near the true gradient.
        let slope = sdf.field().sample_with(&p, Gradient::Slope).gradient;
        assert!((slope - (p - apex) / r).norm() < tol, "slope {slope} not pointing away from the apex at {p}");
        worst = worst.max((s.gradient - fd).norm() * r / g.voxel_size());
        checked += 1;
    }
    assert!(checked > 1000, "{checked} points checked");
    eprintln!("worst |grad − fd| · r / h = {worst:.3}");
}

#[test]
fn queries_outside_the_grid_continue_the_field_and_saturate() {
    let g = Grid::new(Point3::origin(), 0.01, [20, 20, 20]).unwrap();
    let (sdf, _) = Sdf::from_points(g, 0.1, &[[0.105, 0.105, 0.185]], &Fill::Surface).unwrap();
    let f = sdf.field();
    // Just inside the last voxel centre vs just beyond it: continuous.
    let inside = f.sample(&Point3::new(0.105, 0.105, 0.195 - 1e-9));
    let beyond = f.sample(&Point3::new(0.105, 0.105, 0.195 + 1e-9));
    assert!((inside.distance - beyond.distance).abs() < 1e-6);
    // Straight up out of the grid the distance grows one for one.
    let far = f.sample(&Point3::new(0.105, 0.105, 0.235));
    assert!((far.distance - 0.05).abs() < 1e-6, "{}", far.distance);
    assert!((far.gradient - Vector3::z()).norm() < 1e-6);
    // Far away it saturates at the truncation with zero gradient.
    let gone = f.sample(&Point3::new(5.0, -3.0, 1.0));
    assert_eq!((gone.distance, gone.gradient), (0.1, Vector3::zeros()));
    // Non-finite queries are NaN, not a panic or a wrong number.
    assert!(f.sample(&Point3::new(f64::NAN, 0.0, 0.0)).distance.is_nan());
    assert!(f.sample(&Point3::new(0.0, f64::INFINITY, 0.0)).gradient.x.is_nan());
}
