//! End to end: a jpp-sim scene rendered by the virtual camera → PLY files
//! → `jpp sdf`'s reader and the SDF → distances that agree with the
//! scene's true geometry where the camera could see.
#![allow(clippy::unwrap_used)]

use jpp_sdf::{Fill, Grid, Sdf};
use jpp_server::cloud_io::read_cloud;
use jpp_sim::camera::{Camera, Hit, distance_to_scene, render, scene_shapes};
use jpp_sim::cloud::write_ply;
use jpp_sim::scene::{SceneConfig, generate};
use nalgebra::Point3;

#[test]
fn rendered_environment_clouds_build_an_sdf_that_matches_the_scene() {
    let scene = generate(&SceneConfig { seed: 2, place_clutter: 6, ..SceneConfig::default() }).unwrap();
    let t = scene.table("place").unwrap().clone();
    let eye = [t.centre[0] - 0.45, t.centre[1] * 0.6, 0.55];
    let cam = Camera::looking_at(eye, [t.centre[0], t.centre[1], 0.0], 320, 240, 55.0);
    let r = render(&scene, &cam, 3).unwrap();
    let target = scene.object_index("target");
    let env = r.environment_cloud(target);

    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("environment.ply");
    write_ply(&path, &env).unwrap();
    let read = read_cloud(&path).unwrap();
    assert_eq!(read.len(), env.len());
    for (a, b) in read.iter().zip(&env) {
        assert!((a - b).norm() < 1e-6, "f32 round trip");
    }

    // The place table's volume at 1 cm, occlusion fill from the camera.
    let h = 0.01;
    let min = Point3::new(t.centre[0] - 0.25, t.centre[1] - 0.25, -0.03);
    let max = Point3::new(t.centre[0] + 0.25, t.centre[1] + 0.25, 0.3);
    let grid = Grid::from_bounds(min, max, h).unwrap();
    let grid2 = grid.clone();
    let fill = Fill::Occlusion { camera: Point3::from(eye), thickness: 0.3 };
    let (sdf, _) = Sdf::from_points(grid2, 0.1, &read, &fill).unwrap();
    let field = sdf.field();

    // Inside every clutter object on the place table (its centre): occupied.
    for (i, o) in scene.objects.iter().enumerate() {
        if o.table != "place" || Some(i) == target {
            continue;
        }
        let c = o.pose.iso() * Point3::new(0.0, 0.0, o.object.height() / 2.0);
        let d = field.sample(&c).distance;
        assert!(d <= h, "{} centre {c}: sdf {d}", o.id);
    }
    // Free space the camera saw (6 cm in front of what each ray hit), more
    // than 3 voxels from any solid: with the surface fill (no shadows),
    // positive and no nearer than the true distance less the voxel's reach
    // (the cloud samples true surfaces, so its nearest point is never
    // nearer than the nearest solid).
    let (surface, _) = Sdf::from_points(grid, 0.1, &read, &Fill::Surface).unwrap();
    let free = surface.field();
    let shapes = scene_shapes(&scene);
    let e = Point3::from(eye);
    let mut checked = 0;
    for (p, hit) in r.points.iter().zip(&r.hits).step_by(7) {
        if *hit == Hit::None {
            continue;
        }
        let q = p - (p - e).normalize() * 0.06;
        let inside = (0..3).all(|k| q[k] > min[k] + 0.05 && q[k] < max[k] - 0.05);
        let (truth, _) = distance_to_scene(&shapes, &q);
        if !inside || truth < 3.0 * h {
            continue;
        }
        let d = free.sample(&q).distance;
        assert!(d > 0.0, "free point {q} (true distance {truth}) has sdf {d}");
        assert!(d >= truth.min(0.1) - 1.5 * h, "free point {q}: sdf {d} < true distance {truth}");
        checked += 1;
    }
    assert!(checked > 200, "{checked}");
}
