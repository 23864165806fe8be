//! Object library, scene generation and files, and the depth camera.
#![allow(clippy::unwrap_used)]

use jpp_sim::camera::{Camera, Hit, distance_to_scene, render, scene_shapes};
use jpp_sim::object::{Split, in_split, standard_library, ycb_like};
use jpp_sim::pose::Pose;
use jpp_sim::scene::{Scene, SceneConfig, generate};
use jpp_sim::world::{SimParams, SimWorld};
use nalgebra::{Point3, Vector3};

#[test]
fn library_has_a_fixed_split_with_enough_training_objects() {
    let lib = standard_library();
    let train = in_split(&lib, Split::Train);
    let test = in_split(&lib, Split::Test);
    assert!(train.len() >= 100 && test.len() >= 20, "{} / {}", train.len(), test.len());
    for o in &lib {
        o.validate().unwrap();
    }
    let mut names: Vec<_> = lib.iter().map(|o| o.name.clone()).collect();
    names.sort();
    names.dedup();
    assert_eq!(names.len(), lib.len(), "names are unique");
    // The split is a function of the name alone.
    assert_eq!(standard_library(), lib);
    // DESIGN.md §5 sizes.
    let size = |n: &str| {
        let o = ycb_like().into_iter().find(|o| o.name == n).unwrap();
        let (lo, hi) = o.local_aabb();
        hi - lo
    };
    assert!((size("cracker_box") - Vector3::new(0.060, 0.158, 0.210)).norm() < 1e-6);
    assert!((size("chips_can") - Vector3::new(0.075, 0.075, 0.250)).norm() < 1e-6);
    assert!((size("coffee_can") - Vector3::new(0.102, 0.102, 0.139)).norm() < 1e-6);
    // Every object rests on z = 0 in its own frame.
    for o in &lib {
        assert!(o.local_aabb().0.z.abs() < 1e-6, "{}", o.name);
    }
}

#[test]
fn scenes_are_deterministic_for_a_seed() {
    let cfg = SceneConfig { seed: 11, place_clutter: 6, pick_clutter: 2, ..SceneConfig::default() };
    let a = generate(&cfg).unwrap();
    assert_eq!(a.to_json(), generate(&cfg).unwrap().to_json());
    let b = generate(&SceneConfig { seed: 12, ..cfg }).unwrap();
    assert_ne!(a.to_json(), b.to_json());
    assert_eq!(Scene::from_json(&a.to_json()).unwrap(), a);
}

#[test]
fn generated_objects_stand_apart_on_their_tables_and_stay_put_in_physics() {
    for seed in 0..4 {
        let cfg = SceneConfig { seed, place_clutter: 7, pick_clutter: 2, ..SceneConfig::default() };
        let s = generate(&cfg).unwrap();
        assert_eq!(s.objects.len(), 10);
        for (i, o) in s.objects.iter().enumerate() {
            let t = s.table(&o.table).unwrap();
            let p = o.pose.iso();
            assert!(t.contains_xy(p.translation.x, p.translation.y, o.object.footprint_radius()), "{}", o.id);
            assert!((p.translation.z - t.height).abs() < 1e-12);
            assert!(s.clearance(i) >= cfg.min_gap - 1e-6, "{} {}", o.id, s.clearance(i));
            assert!(o.object.split() == Split::Train);
        }
        // Stable: a second of physics moves nothing.
        let mut sim = SimWorld::new(&s, &SimParams::default()).unwrap();
        sim.wait(1.0);
        for (i, o) in s.objects.iter().enumerate() {
            let (x0, x) = (o.pose.iso(), sim.object_pose(i));
            let moved = (x.translation.vector - x0.translation.vector).norm();
            assert!(moved < 0.005, "seed {seed}: {} moved {moved}", o.id);
            let t = o.object.tilt(&x.rotation, &x0.rotation).to_degrees();
            assert!(t < 2.0, "seed {seed}: {} {} tilted {t}°", o.id, o.object.name);
        }
    }
}

#[test]
fn too_much_clutter_and_bad_files_are_clear_errors() {
    let e = generate(&SceneConfig { place_clutter: 200, ..SceneConfig::default() }).unwrap_err();
    assert!(e.to_string().contains("no free spot"), "{e}");
    let good = generate(&SceneConfig::default()).unwrap();
    let mut s = good.clone();
    s.objects[1].table = "kitchen".into();
    assert!(s.validate().unwrap_err().to_string().contains("unknown table"));
    let mut s = good.clone();
    s.objects[1].id = s.objects[0].id.clone();
    assert!(s.validate().unwrap_err().to_string().contains("twice"));
    for id in ["../escape", "environment", ""] {
        let mut s = good.clone();
        s.objects[1].id = id.into();
        assert!(s.validate().unwrap_err().to_string().contains("must be letters"), "{id:?}");
    }
    let mut s = good.clone();
    s.objects[0].pose.position[2] = f64::NAN;
    assert!(s.validate().unwrap_err().to_string().contains("non-finite"));
    // A quaternion whose norm overflows, a position rapier's f32 cannot hold.
    for (i, v) in [(3, 1e200), (0, 1e39)] {
        let mut s = good.clone();
        if i == 3 {
            s.objects[0].pose.orientation[3] = v;
        } else {
            s.objects[0].pose.position[0] = v;
        }
        assert!(s.validate().unwrap_err().to_string().contains("beyond"), "{v}");
    }
    // Table names name the views' folders; friction below 0 drives sliding.
    for (name, what) in [("../escape", "must be letters"), ("place", "appears twice")] {
        let mut s = good.clone();
        s.tables[0].name = name.into();
        assert!(s.validate().unwrap_err().to_string().contains(what), "{name}");
    }
    let mut s = good.clone();
    s.tables[0].friction = -2.0;
    assert!(s.validate().unwrap_err().to_string().contains("friction must be"));
    let mut s = good;
    s.objects[0].object.mass = -1.0;
    assert!(s.validate().unwrap_err().to_string().contains("mass"));
    let e = Scene::from_json("{\"tables\": 3}").unwrap_err();
    assert!(e.to_string().contains("malformed JSON"), "{e}");
}

#[test]
fn physics_settings_out_of_range_are_named_before_a_world_is_built() {
    let scene = generate(&SceneConfig::default()).unwrap();
    assert!(SimWorld::new(&scene, &SimParams::default()).is_ok());
    type Set = fn(&mut SimParams);
    let cases: [(&str, Set); 10] = [
        ("dt", |p| p.dt = 0.0),
        // Endless steps, and 0 once rapier takes it as f32.
        ("dt", |p| p.dt = 1e-300),
        ("link_mass", |p| p.link_mass = 1e-46),
        ("finger_speed", |p| p.finger_speed = -2.0),
        ("flex_torque", |p| p.flex_torque = f64::NAN),
        ("distal_torque", |p| p.distal_torque = 0.0),
        ("motor_gain", |p| p.motor_gain = f64::INFINITY),
        ("link_mass", |p| p.link_mass = -1.0),
        ("contact_frequency", |p| p.contact_frequency = 0.0),
        ("solver_iterations", |p| p.solver_iterations = 0),
    ];
    for (name, set) in cases {
        let mut p = SimParams::default();
        set(&mut p);
        let e = SimWorld::new(&scene, &p).err().unwrap_or_else(|| panic!("{name}: accepted"));
        assert!(e.to_string().contains(name), "{name}: {e}");
    }
}

fn exact(mut c: Camera) -> Camera {
    c.noise_std = 0.0;
    c.dropout = 0.0;
    c
}

#[test]
fn a_camera_looking_straight_down_at_a_bare_table_sees_its_height() {
    let mut s = generate(&SceneConfig { place_clutter: 0, ..SceneConfig::default() }).unwrap();
    s.objects.clear();
    s.target = None;
    let t = s.table("place").unwrap().clone();
    let cam = exact(Camera::looking_at([t.centre[0], t.centre[1], 0.6], [t.centre[0], t.centre[1], 0.0], 64, 48, 40.0));
    let r = render(&s, &cam, 0).unwrap();
    let hits = r.hits.iter().filter(|h| **h != Hit::None).count();
    assert!(hits > 64 * 48 / 2, "{hits}");
    for (d, h) in r.depth.iter().zip(&r.hits) {
        if *h != Hit::None {
            // Closed form: the optical axis is vertical, so z-depth is the height.
            assert!((*d as f64 - 0.6).abs() < 1e-5, "{d}");
        }
    }
}

#[test]
fn every_rendered_point_lies_on_a_visible_surface_of_what_it_is_labelled() {
    let s = generate(&SceneConfig { seed: 3, place_clutter: 6, pick_clutter: 2, ..SceneConfig::default() }).unwrap();
    let cam = exact(Camera::looking_at([0.05, 0.3, 0.6], [0.5, 0.3, 0.0], 160, 120, 55.0));
    let r = render(&s, &cam, 1).unwrap();
    let shapes = scene_shapes(&s);
    let eye = Point3::from(cam.pose.iso().translation.vector);
    let mut n = 0;
    for (p, h) in r.points.iter().zip(&r.hits) {
        if *h == Hit::None {
            continue;
        }
        // On a surface of the labelled solid.
        let own: Vec<_> = shapes.iter().filter(|(k, _, _)| k == h).cloned().collect();
        let (d, _) = distance_to_scene(&own, p);
        assert!(d < 1e-4, "point {p} is {d} m from its {h:?}");
        // Seen from the camera: no solid lies between it and the point
        // (sampled every 2 mm), so no point comes from a face turned away
        // (the front of its own solid would hide it).
        if n % 4 == 0 {
            let dir = p - eye;
            let steps = ((dir.norm() - 0.002) / 0.002) as usize;
            for k in 1..steps {
                let q = eye + dir.normalize() * (k as f64 * 0.002);
                let (d, what) = distance_to_scene(&shapes, &q);
                assert!(d > 0.0, "point {p} ({h:?}) is hidden behind {what:?} at {q}");
            }
        }
        n += 1;
    }
    assert!(n > 5000, "{n}");
    // Each object in view has a segmented cloud, and the environment cloud
    // of the target leaves the target out.
    let target = s.object_index("target").unwrap();
    let env = r.environment_cloud(Some(target));
    assert_eq!(env.len() + r.object_cloud(target).len(), n);
}

#[test]
fn noise_and_dropout_match_their_settings_and_repeat_for_a_seed() {
    let s = generate(&SceneConfig { seed: 5, ..SceneConfig::default() }).unwrap();
    let mut cam = Camera::looking_at([0.05, 0.3, 0.6], [0.5, 0.3, 0.0], 160, 120, 55.0);
    cam.noise_std = 0.002;
    cam.dropout = 0.05;
    let r = render(&s, &cam, 7).unwrap();
    let clean = render(&s, &exact(cam.clone()), 7).unwrap();
    assert_eq!(r.depth, render(&s, &cam, 7).unwrap().depth, "same seed, same frame");
    assert_ne!(r.depth, render(&s, &cam, 8).unwrap().depth);
    let seen = clean.hits.iter().filter(|h| **h != Hit::None).count() as f64;
    let dropped = clean.hits.iter().zip(&r.hits).filter(|(a, b)| **a != Hit::None && **b == Hit::None).count() as f64;
    let rate = dropped / seen;
    // Binomial: 5 % of ~15 000 pixels, ± 5 standard deviations.
    let sd = (0.05 * 0.95 / seen).sqrt();
    assert!((rate - 0.05).abs() < 5.0 * sd, "dropout {rate}");
    // Range error along each ray: mean ≈ 0, standard deviation ≈ 2 mm.
    let errs: Vec<f64> = r
        .points
        .iter()
        .zip(&clean.points)
        .zip(&r.hits)
        .filter(|(_, h)| **h != Hit::None)
        .map(|((a, b), _)| {
            let eye = cam.pose.iso().translation.vector;
            (a.coords - eye).norm() - (b.coords - eye).norm()
        })
        .collect();
    let m = errs.iter().sum::<f64>() / errs.len() as f64;
    let sd = (errs.iter().map(|e| (e - m).powi(2)).sum::<f64>() / errs.len() as f64).sqrt();
    assert!(m.abs() < 1e-4 && (sd - 0.002).abs() < 1e-4, "mean {m} sd {sd}");
}

#[test]
fn the_depth_png_holds_millimetres() {
    let s = generate(&SceneConfig::default()).unwrap();
    let cam = exact(Camera::looking_at([0.05, 0.3, 0.6], [0.5, 0.3, 0.0], 80, 60, 55.0));
    let r = render(&s, &cam, 0).unwrap();
    let bytes = r.depth_png().unwrap();
    let dec = png::Decoder::new(std::io::Cursor::new(bytes));
    let mut reader = dec.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    assert_eq!((info.width, info.height), (80, 60));
    for (k, d) in r.depth.iter().enumerate() {
        let mm = u16::from_be_bytes([buf[2 * k], buf[2 * k + 1]]);
        assert_eq!(mm, (d * 1000.0).round() as u16);
    }
}

#[test]
fn bad_cameras_are_rejected() {
    let s = generate(&SceneConfig::default()).unwrap();
    let mut cam = Camera::looking_at([0.0, 0.0, 1.0], [0.5, 0.0, 0.0], 10, 10, 50.0);
    cam.fx = -1.0;
    assert!(render(&s, &cam, 0).is_err());
    let mut cam = Camera::looking_at([0.0, 0.0, 1.0], [0.5, 0.0, 0.0], 10, 10, 50.0);
    cam.width = usize::MAX / 2;
    cam.height = 4;
    assert!(render(&s, &cam, 0).is_err());
    let mut cam = Camera::looking_at([0.0, 0.0, 1.0], [0.5, 0.0, 0.0], 10, 10, 50.0);
    cam.dropout = 1.5;
    assert!(render(&s, &cam, 0).is_err());
    let mut cam = Camera::looking_at([0.0, 0.0, 1.0], [0.5, 0.0, 0.0], 10, 10, 50.0);
    cam.pose = Pose { orientation: [0.0; 4], ..cam.pose };
    assert!(render(&s, &cam, 0).is_err());
}

/// `ObjectSpec::centre_of_mass` against the centroid of the solid itself:
/// a Monte Carlo estimate over the object's bounding box, a point counted
/// where parry puts it inside a part. Objects whose parts overlap (where
/// the volume-weighted mean counts the overlap twice) are measured by how
/// much the sampled volume falls short of the parts' sum, and skipped.
#[test]
fn the_centre_of_mass_is_the_centroid_of_the_solid() {
    use jpp_sim::pose::{to_rapier, to_rvec};
    use rand::rngs::Xoshiro256PlusPlus;
    use rand::{RngExt, SeedableRng};

    let mut rng = Xoshiro256PlusPlus::seed_from_u64(5);
    let mut checked = 0;
    for o in standard_library().iter().filter(|o| o.parts.len() > 1).take(12) {
        let (lo, hi) = o.local_aabb();
        let shapes: Vec<_> = o.shapes().into_iter().map(|(s, x)| (s, to_rapier(&x))).collect();
        let (mut sum, mut inside, n) = (Vector3::zeros(), 0usize, 200_000);
        for _ in 0..n {
            let p =
                Vector3::new(rng.random_range(lo.x..hi.x), rng.random_range(lo.y..hi.y), rng.random_range(lo.z..hi.z));
            if shapes.iter().any(|(s, x)| s.distance_to_point(x, to_rvec(&p), true) <= 0.0) {
                sum += p;
                inside += 1;
            }
        }
        let box_volume = (hi - lo).product();
        let volume = box_volume * inside as f64 / n as f64;
        if (volume - o.volume()).abs() > 0.03 * o.volume() {
            continue;
        }
        let centroid = sum / inside as f64;
        let com = o.centre_of_mass();
        assert!((centroid - com.coords).norm() < 2e-3, "{}: {centroid:?} against {com:?}", o.name);
        checked += 1;
    }
    assert!(checked >= 3, "only {checked} multi-part objects without overlapping parts");
}
