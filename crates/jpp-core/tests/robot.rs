//! Robot model: the bundled iiwa against its DH parameters, Jacobians
//! against central differences, IK round trips, URDF features and errors.
#![allow(clippy::unwrap_used)]

use std::f64::consts::FRAC_PI_2;
use std::path::Path;

use jpp_core::Error;
use jpp_core::robot::{Chain, IkOptions, IkStatus, IkTarget, RobotModel, solve_ik};
use nalgebra::{Isometry3, Matrix4, Point3, Vector3};

fn bundled() -> RobotModel {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/robots/iiwa7_reflex/iiwa7_reflex.urdf");
    RobotModel::from_urdf_file(&path, &[]).unwrap()
}

/// Deterministic uniform numbers in [0, 1).
struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
    fn within(&mut self, chain: &Chain) -> Vec<f64> {
        (0..chain.dof())
            .map(|i| {
                let (l, h) = (chain.lower()[i].max(-3.0), chain.upper()[i].min(3.0));
                l + (h - l) * self.next()
            })
            .collect()
    }
}

/// Classic DH of the iiwa 7 R800, written out independently of the URDF:
/// `T = Πᵢ Rz(qᵢ) Tz(dᵢ) Tx(aᵢ) Rx(αᵢ)` with `a = 0`.
fn iiwa_dh(q: &[f64]) -> Matrix4<f64> {
    let d = [0.34, 0.0, 0.40, 0.0, 0.40, 0.0, 0.126];
    let alpha = [-FRAC_PI_2, FRAC_PI_2, FRAC_PI_2, -FRAC_PI_2, -FRAC_PI_2, FRAC_PI_2, 0.0];
    let mut t = Matrix4::identity();
    for i in 0..7 {
        let (st, ct) = q[i].sin_cos();
        let (sa, ca) = alpha[i].sin_cos();
        #[rustfmt::skip]
        let a = Matrix4::new(
            ct, -st * ca,  st * sa, 0.0,
            st,  ct * ca, -ct * sa, 0.0,
            0.0,      sa,       ca, d[i],
            0.0,     0.0,      0.0, 1.0,
        );
        t *= a;
    }
    t
}

#[test]
fn bundled_iiwa_fk_matches_its_dh_parameters() {
    let model = bundled();
    let chain = Chain::new(&model, "iiwa_link_0", "iiwa_link_ee").unwrap();
    assert_eq!(chain.dof(), 7);
    let limits: Vec<f64> =
        [170.0f64, 120.0, 170.0, 120.0, 170.0, 120.0, 175.0].iter().map(|d| d.to_radians()).collect();
    for (i, lim) in limits.iter().enumerate() {
        assert!((chain.upper()[i] - lim).abs() < 1e-12 && (chain.lower()[i] + lim).abs() < 1e-12);
    }
    let mut rng = Lcg(1);
    for _ in 0..500 {
        let q = rng.within(&chain);
        let x = chain.tip_pose(&q).unwrap().to_homogeneous();
        let want = iiwa_dh(&q);
        let err = (x - want).abs().max();
        assert!(err < 1e-9, "q = {q:?}: max |ΔT| = {err:e}");
    }
    // The zero configuration stands straight up: flange at 0.34 + 0.4 + 0.4 + 0.126.
    let top = chain.tip_pose(&[0.0; 7]).unwrap();
    assert!((top.translation.vector - Vector3::new(0.0, 0.0, 1.266)).norm() < 1e-12);
}

/// ∂p/∂q and the angular Jacobian of a point on `link` against central differences.
fn check_jacobian(model: &RobotModel, base: &str, link: &str, seed: u64) {
    let chain = Chain::new(model, base, link).unwrap();
    let n = chain.dof();
    let mut rng = Lcg(seed);
    let k = chain.len() - 1;
    let mut frames = vec![Isometry3::identity(); chain.len()];
    for _ in 0..50 {
        let q = rng.within(&chain);
        let p_l = Point3::new(rng.next() - 0.5, rng.next() - 0.5, rng.next() - 0.5) * 0.2;
        chain.fk(&q, &mut frames).unwrap();
        let p_b = frames[k] * p_l;
        let (mut lin, mut ang) = (vec![0.0; 3 * n], vec![0.0; 3 * n]);
        chain.jacobian(&frames, k, &p_b, &mut lin, &mut ang);
        let h = 1e-6;
        for j in 0..n {
            let (mut qp, mut qm) = (q.clone(), q.clone());
            qp[j] += h;
            qm[j] -= h;
            let (xp, xm) = (chain.tip_pose(&qp).unwrap(), chain.tip_pose(&qm).unwrap());
            let dp = ((xp * p_l) - (xm * p_l)) / (2.0 * h);
            let dw = (xp.rotation * xm.rotation.inverse()).scaled_axis() / (2.0 * h);
            for r in 0..3 {
                assert!((lin[r * n + j] - dp[r]).abs() < 1e-6, "{link}: ∂p{r}/∂q{j} {} vs {}", lin[r * n + j], dp[r]);
                assert!((ang[r * n + j] - dw[r]).abs() < 1e-6, "{link}: ∂ω{r}/∂q{j} {} vs {}", ang[r * n + j], dw[r]);
            }
        }
    }
}

#[test]
fn jacobians_match_central_differences() {
    let model = bundled();
    check_jacobian(&model, "iiwa_link_0", "iiwa_link_ee", 2);
    check_jacobian(&model, "iiwa_link_0", "iiwa_link_4", 3);
    // Through the hand: preshape, flexion and the mimicking distal joint.
    check_jacobian(&model, "iiwa_link_0", "reflex_distal_1", 4);
    check_jacobian(&model, "iiwa_link_0", "reflex_distal_2", 5);
    let features = features();
    check_jacobian(&features, "base", "finger_b", 6);
}

#[test]
fn hand_joints_follow_the_reflex_layout() {
    let model = bundled();
    let f1 = Chain::new(&model, "reflex_palm", "reflex_distal_1").unwrap();
    let f2 = Chain::new(&model, "reflex_palm", "reflex_distal_2").unwrap();
    let f3 = Chain::new(&model, "reflex_palm", "reflex_distal_3").unwrap();
    assert_eq!(f1.joint_names(), ["reflex_preshape", "reflex_flex_1"]);
    // Finger 2's swivel mimics finger 1's preshape joint, off its chain:
    // the preshape becomes finger 2's first variable, and turns it the other way.
    assert_eq!(f2.joint_names(), ["reflex_preshape", "reflex_flex_2"]);
    let (a, b) = (f1.tip_pose(&[0.5, 0.0]).unwrap(), f2.tip_pose(&[0.5, 0.0]).unwrap());
    let (a0, b0) = (f1.tip_pose(&[0.0, 0.0]).unwrap(), f2.tip_pose(&[0.0, 0.0]).unwrap());
    let swivel = |x: Isometry3<f64>, x0: Isometry3<f64>| (x.rotation * x0.rotation.inverse()).scaled_axis();
    assert!((swivel(a, a0) - Vector3::x() * 0.5).norm() < 1e-12);
    assert!((swivel(b, b0) + Vector3::x() * 0.5).norm() < 1e-12);
    assert_eq!(f3.joint_names(), ["reflex_flex_3"]);
    // The distal link turns 0.6 × the proximal flexion: at flexion 1 rad the
    // distal link's x axis is 1.6 rad from the palm's (about the finger's +y).
    let x = f1.tip_pose(&[0.0, 1.0]).unwrap();
    let angle = x.rotation.angle();
    assert!((angle - 1.6).abs() < 1e-12, "{angle}");
    // Flexion closes the hand: fingers 1 and 2 (at palm z > 0) move their
    // tips towards −z, finger 3 towards +z, and the opening at zero flexion
    // is the documented 0.082 m between the opposing 18 mm thick fingers.
    let tip_z = |x: Isometry3<f64>| (x * Point3::new(0.045, 0.0, 0.0)).z;
    for f in [&f1, &f2] {
        assert!(tip_z(f.tip_pose(&[0.0, 0.5]).unwrap()) < tip_z(f.tip_pose(&[0.0, 0.0]).unwrap()) - 0.05);
    }
    assert!(tip_z(f3.tip_pose(&[0.5]).unwrap()) > tip_z(f3.tip_pose(&[0.0]).unwrap()) + 0.05);
    let gap = f1.tip_pose(&[0.0, 0.0]).unwrap().translation.z - f3.tip_pose(&[0.0]).unwrap().translation.z - 0.018;
    assert!((gap - 0.082).abs() < 1e-12, "{gap}");
    // The approach axis: the palm's +x is the flange's +z.
    let arm = Chain::new(&model, "iiwa_link_0", "reflex_tcp").unwrap();
    let tcp = arm.tip_pose(&[0.0; 7]).unwrap();
    assert!((tcp.rotation * Vector3::x() - Vector3::z()).norm() < 1e-12);
    assert!((tcp.translation.vector - Vector3::new(0.0, 0.0, 1.266 + 0.12)).norm() < 1e-12);
}

#[test]
fn ik_round_trips_random_configurations() {
    let model = bundled();
    let chain = Chain::new(&model, "iiwa_link_0", "iiwa_link_ee").unwrap();
    let mut rng = Lcg(7);
    let opts = IkOptions::default();
    let (mut ok, mut converged, trials) = (0, 0, 1000);
    for t in 0..trials {
        let q = rng.within(&chain);
        let target = chain.tip_pose(&q).unwrap();
        let seed = rng.within(&chain);
        let r = solve_ik(&chain, &IkTarget::pose(&target), &seed, &IkOptions { seed: t, ..opts }).unwrap();
        let reached = chain.tip_pose(&r.q).unwrap();
        let pe = (reached.translation.vector - target.translation.vector).norm();
        let oe = (reached.rotation * target.rotation.inverse()).angle();
        assert!(r.q.iter().zip(chain.lower().iter().zip(chain.upper())).all(|(q, (l, u))| q >= l && q <= u));
        assert!((pe - r.position_error).abs() < 1e-9 && (oe - r.orientation_error).abs() < 1e-6);
        if pe <= 1e-3 && oe <= 0.01 {
            ok += 1;
        }
        // Converged means within the (tighter) solver tolerances.
        if r.status == IkStatus::Converged {
            converged += 1;
            assert!(pe <= opts.position_tolerance && oe <= opts.orientation_tolerance * 1.0001);
        }
    }
    println!("IK: {ok}/{trials} reached within 1 mm and 0.01 rad, {converged} converged");
    assert!(ok * 100 >= trials * 99, "{ok}/{trials}");
}

#[test]
fn unreachable_targets_are_reported_not_panicked() {
    let model = bundled();
    let chain = Chain::new(&model, "iiwa_link_0", "iiwa_link_ee").unwrap();
    let far = IkTarget::position(Point3::new(3.0, 0.0, 0.5));
    let r = solve_ik(&chain, &far, &[0.0; 7], &IkOptions { restarts: 3, ..IkOptions::default() }).unwrap();
    assert_eq!(r.status, IkStatus::NotConverged);
    assert!(r.position_error > 1.5, "{}", r.position_error);
    assert!(matches!(solve_ik(&chain, &far, &[0.0; 3], &IkOptions::default()), Err(Error::SizeMismatch { .. })));
    // A NaN seed or target: an error by name, not 30 restarts that all
    // lose to a NaN error and a NaN joint vector "not converged".
    let mut nan_seed = [0.0; 7];
    nan_seed[2] = f64::NAN;
    let e = solve_ik(&chain, &far, &nan_seed, &IkOptions::default()).unwrap_err();
    assert!(e.to_string().contains("IK seed joint 2 is NaN"), "{e}");
    let nan_target = IkTarget::position(Point3::new(0.5, f64::NAN, 0.5));
    assert!(matches!(solve_ik(&chain, &nan_target, &[0.0; 7], &IkOptions::default()), Err(Error::InvalidInput(_))));
    let bad_weight = IkTarget { orientation_weight: -1.0, ..IkTarget::pose(&Isometry3::translation(0.5, 0.0, 0.5)) };
    assert!(matches!(solve_ik(&chain, &bad_weight, &[0.0; 7], &IkOptions::default()), Err(Error::InvalidInput(_))));
}

fn features() -> RobotModel {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data");
    RobotModel::from_urdf_file(&dir.join("features.urdf"), &[dir.join("pkgs")]).unwrap()
}

#[test]
fn urdf_features_load_and_move_as_written() {
    let m = features();
    let chain = Chain::new(&m, "base", "finger_b").unwrap();
    assert_eq!(chain.joint_names(), ["spin", "lift", "grip"]);
    assert_eq!(chain.lower()[0], f64::NEG_INFINITY);
    let turntable = &m.links[m.link("turntable").unwrap()];
    match &turntable.collision[0].1 {
        jpp_core::robot::Geometry::Mesh { path, scale } => {
            assert!(path.ends_with("demo_pkg/meshes/link.stl"));
            assert_eq!(*scale, Vector3::new(1.0, 1.0, 2.0));
        }
        g => panic!("expected a mesh, got {g:?}"),
    }
    // grip_mirror = −2·grip + 0.1 about y, after grip about x.
    let (spin, lift, grip) = (0.7, 0.3, 0.4);
    let x = chain.tip_pose(&[spin, lift, grip]).unwrap();
    let iso = |xyz: [f64; 3], rpy: [f64; 3]| {
        Isometry3::from_parts(
            nalgebra::Translation3::new(xyz[0], xyz[1], xyz[2]),
            nalgebra::UnitQuaternion::from_euler_angles(rpy[0], rpy[1], rpy[2]),
        )
    };
    let rot = |axis: Vector3<f64>, a: f64| Isometry3::rotation(axis * a);
    let want = iso([0.0, 0.0, 0.1], [0.0, 0.0, 0.3])
        * rot(Vector3::z(), spin)
        * iso([0.2, 0.0, 0.0], [0.1, 0.2, 0.3])
        * Isometry3::translation(0.0, 0.0, lift)
        * iso([0.0, 0.02, 0.0], [0.0; 3])
        * rot(Vector3::x(), grip)
        * iso([0.0, 0.05, 0.0], [0.0; 3])
        * rot(Vector3::y(), -2.0 * grip + 0.1);
    assert!((x.to_homogeneous() - want.to_homogeneous()).abs().max() < 1e-12);
}

#[test]
fn urdf_errors_name_the_file_and_element() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data");
    // Without the package directory, the package:// mesh is missing.
    let err = RobotModel::from_urdf_file(&dir.join("features.urdf"), &[]).unwrap_err();
    let msg = err.to_string();
    assert!(msg.contains("features.urdf") && msg.contains("link 'turntable'") && msg.contains("link.stl"), "{msg}");
    // Malformed XML and unknown links.
    let bad = RobotModel::from_urdf_str("<robot name='x'><link name='a'></robot>", None, &[]).unwrap_err();
    assert!(matches!(bad, Error::Urdf { .. }), "{bad}");
    let dangling = "<robot name='x'><link name='a'/><joint name='j' type='fixed'><parent link='a'/><child link='b'/></joint></robot>";
    let err = RobotModel::from_urdf_str(dangling, None, &[]).unwrap_err().to_string();
    assert!(err.contains("joint 'j'") && err.contains("no link named 'b'"), "{err}");
    let m = bundled();
    assert!(matches!(Chain::new(&m, "reflex_palm", "iiwa_link_0"), Err(Error::NotAChain { .. })));
    assert!(matches!(Chain::new(&m, "nope", "iiwa_link_0"), Err(Error::UnknownName { kind: "link", .. })));
    // Joints in a cycle beside the tree (b → c → b): refused at loading,
    // where a chain through them would loop for ever.
    let joint = |n: &str, p: &str, c: &str| {
        format!("<joint name='{n}' type='fixed'><parent link='{p}'/><child link='{c}'/></joint>")
    };
    let cyclic = format!(
        "<robot name='x'><link name='a'/><link name='b'/><link name='c'/>{}{}</robot>",
        joint("j1", "b", "c"),
        joint("j2", "c", "b")
    );
    let err = RobotModel::from_urdf_str(&cyclic, None, &[]).unwrap_err().to_string();
    assert!(err.contains("cycle"), "{err}");
    // A revolute joint without <limit>: urdf-rs reads limits [0, 0] (the
    // joint frozen); refused by name, as urdfdom refuses it.
    let unlimited = "<robot name='x'><link name='a'/><link name='b'/><joint name='j' type='revolute'>\
                     <parent link='a'/><child link='b'/><axis xyz='0 0 1'/></joint></robot>";
    let err = RobotModel::from_urdf_str(unlimited, None, &[]).unwrap_err().to_string();
    assert!(err.contains("joint 'j'") && err.contains("no <limit>"), "{err}");
    // A chain with no joint has nothing for IK to move: an error, not a panic.
    let still = Chain::new(&m, "iiwa_link_3", "iiwa_link_3").unwrap();
    let e = solve_ik(&still, &IkTarget::position(Point3::new(0.5, 0.0, 0.5)), &[], &IkOptions::default());
    assert!(matches!(e, Err(Error::InvalidInput(_))), "{e:?}");
}

#[test]
fn flat_and_degenerate_shapes_get_a_bounded_cover() {
    use jpp_core::robot::{Geometry, cover};
    let at = Isometry3::identity();
    // A plate of zero thickness, and a cylinder of zero radius: covered
    // by at most 64 cells an axis, not by usize::MAX spheres.
    let plate = [(at, Geometry::Box { half_extents: Vector3::new(0.1, 0.05, 0.0) })];
    let s = cover(&plate, "plate").unwrap();
    assert!(!s.is_empty() && s.len() <= 64 * 64, "{}", s.len());
    for p in [Point3::new(0.1, 0.05, 0.0), Point3::new(-0.03, 0.01, 0.0)] {
        assert!(s.iter().any(|(c, r)| (p - c).norm() <= r + 1e-12), "{p:?} uncovered");
    }
    let rod = [(at, Geometry::Cylinder { radius: 0.0, length: 0.2 })];
    let s = cover(&rod, "rod").unwrap();
    assert!(s.len() <= 64 && s.iter().any(|(c, r)| (Point3::new(0.0, 0.0, 0.1) - c).norm() <= r + 1e-12));
    let bad = [(at, Geometry::Sphere { radius: f64::NAN })];
    assert!(cover(&bad, "bad").is_err());
}

const HAND_TIPS: [&str; 3] = ["reflex_distal_1", "reflex_distal_2", "reflex_distal_3"];

#[test]
fn spheres_cover_every_primitive_of_the_bundled_robot() {
    use jpp_core::robot::{Geometry, cover};
    let model = bundled();
    let mut rng = Lcg(11);
    let mut checked = 0;
    for link in &model.links {
        let spheres = cover(&link.collision, &link.name).unwrap();
        for (x, g) in &link.collision {
            for _ in 0..2000 {
                let (u, v, w) = (rng.next(), rng.next(), rng.next());
                // A uniform point inside the primitive, in its own frame.
                let p = match *g {
                    Geometry::Box { half_extents: h } => {
                        Point3::new((2.0 * u - 1.0) * h.x, (2.0 * v - 1.0) * h.y, (2.0 * w - 1.0) * h.z)
                    }
                    Geometry::Cylinder { radius, length } => {
                        let (r, t) = (radius * u.sqrt(), std::f64::consts::TAU * v);
                        Point3::new(r * t.cos(), r * t.sin(), (w - 0.5) * length)
                    }
                    Geometry::Sphere { radius } => {
                        let d = Vector3::new(2.0 * u - 1.0, 2.0 * v - 1.0, 2.0 * w - 1.0);
                        if d.norm() > 1.0 {
                            continue;
                        }
                        Point3::from(d * radius)
                    }
                    _ => unreachable!("the bundled robot has primitives only"),
                };
                let p_l = x * p;
                assert!(
                    spheres.iter().any(|(c, r)| (p_l - c).norm() <= r + 1e-12),
                    "{}: point {p_l} of {g:?} is in no sphere",
                    link.name
                );
                checked += 1;
            }
        }
    }
    assert!(checked > 20_000, "{checked}");
}

#[test]
fn sphere_and_hand_point_jacobians_match_central_differences() {
    use jpp_core::robot::{SphereSet, TreePoints, surface_points};
    let model = bundled();
    let mut tips = vec!["reflex_palm"];
    tips.extend(HAND_TIPS);
    let spheres = SphereSet::new(&model, "iiwa_link_0", &tips, &Default::default()).unwrap();
    let hand = TreePoints::new(&model, "iiwa_link_0", &HAND_TIPS, |l| surface_points(&l.collision, 0.01)).unwrap();
    // One variable vector: 7 arm joints, the preshape, three flexions.
    assert_eq!(spheres.centers.joint_names().len(), 11);
    assert_eq!(&hand.joint_names()[7..], ["reflex_preshape", "reflex_flex_1", "reflex_flex_2", "reflex_flex_3"]);
    assert_eq!(spheres.radii.len(), spheres.centers.len());
    assert!(hand.len() > 200, "{} hand points", hand.len());
    // A spacing of 0 (or NaN, or one a nanometre fine) is an error, not a
    // loop of usize::MAX steps.
    let palm = &model.links[model.link("reflex_palm").unwrap()].collision;
    for bad in [0.0, -0.01, f64::NAN, 1e-9] {
        assert!(matches!(surface_points(palm, bad), Err(Error::InvalidInput(_))), "{bad}");
    }
    // Outputs of the wrong size say which, with their sizes.
    let n = hand.joint_names().len();
    let mut p = vec![Point3::origin(); hand.len()];
    let e = hand.eval(&vec![0.0; n], &mut p, &mut [0.0; 5]).unwrap_err().to_string();
    assert!(e.contains("point Jacobians") && e.contains(&format!("{}", hand.len() * 3 * n)), "{e}");
    let mut rng = Lcg(12);
    for set in [&spheres.centers, &hand] {
        let n = set.joint_names().len();
        for _ in 0..10 {
            let q: Vec<f64> = (0..n).map(|i| set.lower()[i] + (set.upper()[i] - set.lower()[i]) * rng.next()).collect();
            let (mut p, mut j) = (vec![Point3::origin(); set.len()], vec![0.0; set.len() * 3 * n]);
            set.eval(&q, &mut p, &mut j).unwrap();
            let h = 1e-6;
            let (mut pp, mut pm, mut jj) = (p.clone(), p.clone(), j.clone());
            for v in 0..n {
                let (mut qp, mut qm) = (q.clone(), q.clone());
                qp[v] += h;
                qm[v] -= h;
                set.eval(&qp, &mut pp, &mut jj).unwrap();
                set.eval(&qm, &mut pm, &mut jj).unwrap();
                for i in 0..set.len() {
                    let fd = (pp[i] - pm[i]) / (2.0 * h);
                    for r in 0..3 {
                        let a = j[i * 3 * n + r * n + v];
                        assert!(
                            (a - fd[r]).abs() < 1e-6,
                            "point {i}, ∂{r}/∂{}: {a} vs {}",
                            set.joint_names()[v],
                            fd[r]
                        );
                    }
                }
            }
        }
    }
}

#[test]
fn stl_meshes_are_covered_and_sidecars_override() {
    use jpp_core::robot::{SphereSet, parse_sphere_sidecar};
    let m = features();
    // The tetrahedron (scaled ×2 in z on the turntable) lies inside its spheres.
    let s = SphereSet::new(&m, "base", &["finger_b"], &Default::default()).unwrap();
    let turntable = m.link("turntable").unwrap();
    let spheres = jpp_core::robot::cover(&m.links[turntable].collision, "turntable").unwrap();
    let x = m.links[turntable].collision[0].0;
    let mut rng = Lcg(21);
    for _ in 0..2000 {
        // Uniform in the tetrahedron (0,0,0), (0.04,0,0), (0,0.03,0), (0,0,0.05) by sorted barycentrics.
        let (mut a, mut b, mut c) = (rng.next(), rng.next(), rng.next());
        if a + b > 1.0 {
            (a, b) = (1.0 - a, 1.0 - b);
        }
        if b + c > 1.0 {
            (b, c) = (1.0 - c, 1.0 - a - b);
        } else if a + b + c > 1.0 {
            (a, c) = (1.0 - b - c, a + b + c - 1.0);
        }
        let p = x * Point3::new(0.04 * a, 0.03 * b, 0.05 * 2.0 * c);
        assert!(spheres.iter().any(|(q, r)| (p - q).norm() <= r + 1e-12), "{p}");
    }
    assert!(s.radii.len() >= spheres.len());
    // A sidecar replaces a link's spheres.
    let given =
        parse_sphere_sidecar(r#"{"turntable": [[0, 0, 0.05, 0.1]], "slider": [[0, 0, 0, 0.02], [0, 0, 0.03, 0.02]]}"#)
            .unwrap();
    let s = SphereSet::new(&m, "base", &["finger_b"], &given).unwrap();
    assert_eq!(s.radii, vec![0.1, 0.02, 0.02]);
    assert!(parse_sphere_sidecar(r#"{"a": [[0, 0, 0, -1]]}"#).is_err());
    assert!(parse_sphere_sidecar("not json").is_err());
    // Mesh formats other than STL need a sidecar, and say so.
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data");
    let urdf = r#"<robot name="dae"><link name="a"/><link name="b"><collision><geometry><mesh filename="pkgs/demo_pkg/meshes/link.dae"/></geometry></collision></link>
        <joint name="j" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>"#;
    let m = RobotModel::from_urdf_str(urdf, Some(&dir), &[]).unwrap();
    let err = SphereSet::new(&m, "a", &["b"], &Default::default()).unwrap_err().to_string();
    assert!(err.contains("link.dae") && err.contains("link 'b'") && err.contains("sidecar"), "{err}");
}

#[test]
fn mimics_before_their_joint_and_mimics_of_mimics_move_with_one_variable() {
    // a →(m1, mimics m2)→ b →(m2, mimics j)→ c →(j)→ d, each about z
    // with an arm of 0.1 m in x: the chain a → d has one variable, j, and
    // m2 = 2j + 0.1, m1 = −0.5·m2 + 0.2 = −j + 0.15.
    let joint = |n: &str, p: &str, c: &str, mimic: &str| {
        format!(
            "<joint name='{n}' type='revolute'><parent link='{p}'/><child link='{c}'/>\
             <origin xyz='0.1 0 0'/><axis xyz='0 0 1'/><limit lower='-3' upper='3' effort='1' velocity='1'/>{mimic}</joint>"
        )
    };
    let urdf = |mimics: [&str; 3]| {
        format!(
            "<robot name='x'><link name='a'/><link name='b'/><link name='c'/><link name='d'/>{}{}{}</robot>",
            joint("m1", "a", "b", mimics[0]),
            joint("m2", "b", "c", mimics[1]),
            joint("j", "c", "d", mimics[2])
        )
    };
    let m = RobotModel::from_urdf_str(
        &urdf([
            "<mimic joint='m2' multiplier='-0.5' offset='0.2'/>",
            "<mimic joint='j' multiplier='2' offset='0.1'/>",
            "",
        ]),
        None,
        &[],
    )
    .unwrap();
    let chain = Chain::new(&m, "a", "d").unwrap();
    assert_eq!(chain.joint_names(), ["j"]);
    let q: f64 = 0.4;
    let (q1, q2) = (-q + 0.15, 2.0 * q + 0.1);
    // Planar: the tip at the sum of the arms, each turned by the angles so far.
    let (a1, a2, a3) = (q1, q1 + q2, q1 + q2 + q);
    let want = Point3::new(0.1 + 0.1 * a1.cos() + 0.1 * a2.cos(), 0.1 * a1.sin() + 0.1 * a2.sin(), 0.0);
    let x = chain.tip_pose(&[q]).unwrap();
    assert!((Point3::from(x.translation.vector) - want).norm() < 1e-12, "{x:?} against {want:?}");
    assert!((x.rotation.angle() - a3.abs()).abs() < 1e-12);
    // Mimics in a cycle have no joint that moves by itself: refused.
    let cyclic = urdf(["<mimic joint='m2'/>", "<mimic joint='m1'/>", ""]);
    let err = RobotModel::from_urdf_str(&cyclic, None, &[]).unwrap_err().to_string();
    assert!(err.contains("joint 'm1'") && err.contains("cycle"), "{err}");
}
