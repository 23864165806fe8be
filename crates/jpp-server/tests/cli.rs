//! The `jpp` binary as a user runs it: exit codes and one-line errors.
#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn jpp(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_jpp")).args(args).output().unwrap()
}

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn sdf_args<'a>(cloud: &'a str, out: &'a str) -> Vec<&'a str> {
    vec![
        "sdf",
        "--cloud",
        cloud,
        "--voxel-size",
        "0.01",
        "--min",
        "0,-0.3,-0.05",
        "--max",
        "0.8,0.3,0.35",
        "--out",
        out,
    ]
}

/// A failed run: status 1, nothing on stdout, exactly one line on stderr containing `needle`.
fn assert_fails(out: &Output, needle: &str) {
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "stderr: {stderr}");
    assert!(out.stdout.is_empty());
    assert_eq!(stderr.trim_end().lines().count(), 1, "one line expected: {stderr}");
    assert!(stderr.contains(needle), "'{needle}' not in: {stderr}");
}

#[test]
fn the_bundled_scene_builds_and_writes_npy_json_and_png() {
    let dir = tempfile::tempdir().unwrap();
    let cloud = repo().join("assets/scenes/tabletop/cloud.ply");
    let out = dir.path().join("f.npy");
    let png = dir.path().join("f.png");
    let (cloud, out_s, png_s) = (cloud.to_str().unwrap(), out.to_str().unwrap(), png.to_str().unwrap());
    let mut args = sdf_args(cloud, out_s);
    args.extend(["--fill", "occlusion", "--camera", "-0.2,0.05,0.8", "--png", png_s]);
    let run = jpp(&args);
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    assert!(String::from_utf8_lossy(&run.stdout).contains("[80, 60, 40]"));
    assert!(!String::from_utf8_lossy(&run.stderr).contains("warning"), "{}", String::from_utf8_lossy(&run.stderr));
    let meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("f.json")).unwrap()).unwrap();
    assert_eq!(meta["dims"], serde_json::json!([80, 60, 40]));
    assert_eq!(meta["fill"], "occlusion");
    assert_eq!(
        meta["points"].as_u64().unwrap(),
        meta["points_used"].as_u64().unwrap() + meta["dropped_outside"].as_u64().unwrap()
    );
    let npy = npyz::NpyFile::new(std::fs::File::open(&out).unwrap()).unwrap();
    assert_eq!(npy.shape(), &[80, 60, 40]);
    assert_eq!(npy.order(), npyz::Order::C);
    let values: Vec<f32> = npy.into_vec().unwrap();
    assert!(values.iter().any(|&v| v < 0.0) && values.iter().any(|&v| v > 0.0));
    assert!(values.iter().all(|v| v.abs() <= 0.1));
    let png_bytes = std::fs::read(&png).unwrap();
    assert_eq!(&png_bytes[..8], b"\x89PNG\r\n\x1a\n");
    // A camera that the fill does not use is said to be ignored.
    let mut plain = sdf_args(cloud, out_s);
    plain.extend(["--camera", "-0.2,0.05,0.8"]);
    let run = jpp(&plain);
    assert!(run.status.success() && String::from_utf8_lossy(&run.stderr).contains("--camera is used by"));
}

#[test]
fn bad_input_exits_non_zero_with_a_one_line_reason() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("o.npy");
    let out = out.to_str().unwrap();
    let d = |name: &str| dir.path().join(name).to_str().unwrap().to_string();

    // Missing file.
    let missing = d("missing.ply");
    assert_fails(&jpp(&sdf_args(&missing, out)), "missing.ply");

    // Malformed PLY.
    let bad = d("bad.ply");
    std::fs::write(&bad, "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\nend_header\n0 0 zero\n").unwrap();
    assert_fails(&jpp(&sdf_args(&bad, out)), "bad.ply");
    std::fs::write(&bad, "not a ply file at all\n").unwrap();
    assert_fails(&jpp(&sdf_args(&bad, out)), "malformed PLY");

    // NaN-only clouds (depth cameras write NaN for missing pixels), binary PLY and NPY.
    let nan = d("nan.ply");
    let nans = [nalgebra::Point3::new(f64::NAN, 0.0, 0.0), nalgebra::Point3::new(0.0, f64::INFINITY, 0.0)];
    jpp_server::cloud_io::write_ply(Path::new(&nan), &nans).unwrap();
    assert_fails(&jpp(&sdf_args(&nan, out)), "NaN");
    let nan = d("nan.npy");
    jpp_server::cloud_io::write_npy_f32(Path::new(&nan), &[2, 3], &[f32::NAN; 6]).unwrap();
    assert_fails(&jpp(&sdf_args(&nan, out)), "NaN");

    // Empty cloud.
    let empty = d("empty.ply");
    std::fs::write(
        &empty,
        "ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\nproperty float y\nproperty float z\nend_header\n",
    )
    .unwrap();
    assert_fails(&jpp(&sdf_args(&empty, out)), "no points");

    // min >= max.
    let good = repo().join("assets/scenes/tabletop/cloud.ply");
    let good = good.to_str().unwrap();
    let mut args = sdf_args(good, out);
    args[6] = "0.8,-0.3,-0.05";
    assert_fails(&jpp(&args), "min < max");

    // Over the voxel budget.
    let mut args = sdf_args(good, out);
    args.extend(["--max-voxels", "1000"]);
    assert_fails(&jpp(&args), "budget");

    // Fill without its parameter.
    let mut args = sdf_args(good, out);
    args.extend(["--fill", "occlusion"]);
    assert_fails(&jpp(&args), "--camera");

    // A wrong shape of NPY.
    let npy = d("flat.npy");
    jpp_server::cloud_io::write_npy_f32(Path::new(&npy), &[6], &[0.0; 6]).unwrap();
    assert_fails(&jpp(&sdf_args(&npy, out)), "expected (N, 3)");

    // An array named as its own sidecar would be overwritten by it.
    let json = d("o.json");
    assert_fails(&jpp(&sdf_args(good, &json)), "sidecar");
    assert!(!Path::new(&json).exists());

    // A slice PNG into a folder that is not there: refused after the field
    // was built, and the array and its sidecar, written first, not left.
    let missing = d("no/such/folder/slice.png");
    let mut args = sdf_args(good, out);
    args.extend(["--png", &missing]);
    assert_fails(&jpp(&args), "slice.png");
    assert!(!Path::new(out).with_extension("json").exists());

    // Nothing was written by any of these, and no temporary is left.
    assert!(!Path::new(out).exists());
    let left: Vec<_> = std::fs::read_dir(dir.path()).unwrap().flatten().map(|e| e.file_name()).collect();
    assert!(left.iter().all(|n| !n.to_string_lossy().starts_with(".tmp")), "{left:?}");
}

#[test]
fn usage_errors_come_from_clap_with_status_2() {
    let run = jpp(&["sdf", "--cloud", "x.ply"]);
    assert_eq!(run.status.code(), Some(2));
    let run =
        jpp(&["sdf", "--cloud", "x.ply", "--voxel-size", "0.01", "--min", "0,0", "--max", "1,1,1", "--out", "o.npy"]);
    assert_eq!(run.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&run.stderr).contains("expected X,Y,Z"));
    for seeds in ["x", "0,,1", ""] {
        let run = jpp(&["bench", "--planner-seeds", seeds]);
        assert_eq!(run.status.code(), Some(2), "{seeds:?}");
        assert!(String::from_utf8_lossy(&run.stderr).contains("--planner-seeds"), "{seeds:?}");
    }
    // A repeated seed is refused before any trial runs (its records would
    // be two of one trial, which the report cannot pair).
    assert_fails(&jpp(&["bench", "--planner-seeds", "0,1,0"]), "--planner-seeds lists 0 twice");
}

#[test]
fn a_bench_report_that_cannot_be_written_fails_before_any_trial_runs() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let file = dir.path().join("file");
    std::fs::write(&file, "not a directory").unwrap();
    let below_a_file = file.join("results.md");
    for (report, says) in [(dir.path().to_path_buf(), "is a directory"), (below_a_file, "cannot create")] {
        let args = ["bench", "--suite", "stack", "--trials", "1", "--out", out.to_str().unwrap(), "--report"];
        let run = jpp(&[&args[..], &[report.to_str().unwrap()]].concat());
        let stderr = String::from_utf8_lossy(&run.stderr);
        assert_eq!(run.status.code(), Some(1), "{stderr}");
        assert!(stderr.contains(says), "{stderr}");
        // Refused up front: no trial ran, so none was written.
        assert!(!out.join("trials.json").exists());
    }
}

fn json(out: &Output) -> serde_json::Value {
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
fn fk_and_ik_of_the_bundled_robot_round_trip() {
    let urdf = repo().join("assets/robots/iiwa7_reflex/iiwa7_reflex.urdf");
    let urdf = urdf.to_str().unwrap();
    // Straight up at zero: the flange 1.266 m above the base.
    let fk = json(&jpp(&["fk", "--urdf", urdf, "--q", "0,0,0,0,0,0,0"]));
    let p: Vec<f64> = serde_json::from_value(fk["position"].clone()).unwrap();
    assert!((p[2] - 1.266).abs() < 1e-12 && p[0].abs() < 1e-12, "{p:?}");
    // A bent pose, then IK to it.
    let fk = json(&jpp(&["fk", "--q", "0.3,0.5,-0.2,-1.2,0.4,0.8,-0.5"]));
    let (p, q) = (fk["position"].as_array().unwrap(), fk["quaternion"].as_array().unwrap());
    let s = |v: &[serde_json::Value]| v.iter().map(|x| x.to_string()).collect::<Vec<_>>().join(",");
    let ik = json(&jpp(&["ik", "--position", &s(p), "--quaternion", &s(q)]));
    assert_eq!(ik["status"], "converged");
    let q_ik: Vec<f64> = serde_json::from_value(ik["q"].clone()).unwrap();
    let q_arg = q_ik.iter().map(|v| v.to_string()).collect::<Vec<_>>().join(",");
    let back = json(&jpp(&["fk", "--q", &q_arg]));
    let pb: Vec<f64> = serde_json::from_value(back["position"].clone()).unwrap();
    let pa: Vec<f64> = serde_json::from_value(fk["position"].clone()).unwrap();
    assert!(pa.iter().zip(&pb).all(|(a, b)| (a - b).abs() < 1e-4), "{pa:?} vs {pb:?}");
    // Unreachable: a result, not an error.
    let far = json(&jpp(&["ik", "--position", "3,0,0", "--restarts", "2"]));
    assert_eq!(far["status"], "not_converged");
    assert!(far["position_error"].as_f64().unwrap() > 1.0);
    // A hand chain with the mimicking finger: preshape and flexion are its variables.
    let f2 = json(&jpp(&["fk", "--base", "reflex_palm", "--tip", "reflex_distal_2", "--q", "0.5,0.2"]));
    assert_eq!(f2["joints"], serde_json::json!(["reflex_preshape", "reflex_flex_2"]));
}

#[test]
fn kinematics_misuse_exits_non_zero_with_a_reason() {
    assert_fails(&jpp(&["fk", "--q", "0,0"]), "--q needs 7 values");
    assert_fails(&jpp(&["fk", "--tip", "no_such_link", "--q", "0"]), "no link named 'no_such_link'");
    assert_fails(&jpp(&["ik", "--position", "0.5,0"]), "--position needs 3 values");
    assert_fails(&jpp(&["ik", "--position", "0.5,0,0.5", "--quaternion", "0,0,0,0"]), "must not be zero");
    assert_fails(&jpp(&["fk", "--urdf", "missing.urdf", "--q", "0"]), "missing.urdf");
    assert_fails(&jpp(&["fk", "--package-dir", "pkgs", "--q", "0,0,0,0,0,0,0"]), "--package-dir is for");
}

#[test]
fn grasp_ranks_prior_samples_for_an_object_cloud() {
    let dir = tempfile::tempdir().unwrap();
    // A soup-can-sized cylinder seen from one side, standing at (0.5, 0).
    let pts: Vec<nalgebra::Point3<f64>> = (0..40)
        .flat_map(|i| {
            (0..20).map(move |j| {
                let a = -1.2 + 2.4 * j as f64 / 19.0;
                nalgebra::Point3::new(0.5 - 0.033 * a.cos(), 0.033 * a.sin(), 0.1 * i as f64 / 39.0)
            })
        })
        .collect();
    let cloud = dir.path().join("can.ply");
    jpp_server::cloud_io::write_ply(&cloud, &pts).unwrap();
    let out = jpp(&["grasp", "--object-cloud", cloud.to_str().unwrap(), "--samples", "64", "--top", "3"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v = json(&out);
    let grasps = v["grasps"].as_array().unwrap();
    assert_eq!(grasps.len(), 3);
    let p: Vec<f64> = grasps.iter().map(|g| g["probability"].as_f64().unwrap()).collect();
    assert!(p.windows(2).all(|w| w[0] >= w[1]) && p.iter().all(|p| (0.0..=1.0).contains(p)), "{p:?}");
    for g in grasps {
        let x: Vec<f64> = g["palm"]["position"].as_array().unwrap().iter().map(|c| c.as_f64().unwrap()).collect();
        let d = ((x[0] - 0.5).powi(2) + x[1].powi(2) + (x[2] - 0.05).powi(2)).sqrt();
        assert!(d < 0.4, "palm {x:?} is {d} m from the can");
    }
    assert!(!v["prior_modes"].as_array().unwrap().is_empty());
    assert_eq!((v["points"].as_u64(), v["points_outside"].as_u64()), (Some(pts.len() as u64), Some(0)));
    assert!(out.stderr.is_empty(), "{}", String::from_utf8_lossy(&out.stderr));
    // A stray point 2 m off: left out, counted and warned of.
    let mut stray = pts.clone();
    stray.push(nalgebra::Point3::new(2.5, 0.0, 0.05));
    let far = dir.path().join("stray.ply");
    jpp_server::cloud_io::write_ply(&far, &stray).unwrap();
    let out_far = jpp(&["grasp", "--object-cloud", far.to_str().unwrap(), "--samples", "64", "--top", "3"]);
    assert!(out_far.status.success());
    assert_eq!(json(&out_far)["points_outside"].as_u64(), Some(1));
    assert!(String::from_utf8_lossy(&out_far.stderr).contains("1 of"), "{}", String::from_utf8_lossy(&out_far.stderr));
    // Same seed, same answer.
    let again = jpp(&["grasp", "--object-cloud", cloud.to_str().unwrap(), "--samples", "64", "--top", "3"]);
    assert_eq!(out.stdout, again.stdout);
}

#[test]
fn grasp_errors_are_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let nan = dir.path().join("nan.ply");
    jpp_server::cloud_io::write_ply(&nan, &[nalgebra::Point3::new(f64::NAN, 0.0, 0.0); 20]).unwrap();
    assert_fails(&jpp(&["grasp", "--object-cloud", nan.to_str().unwrap()]), "0 finite points");
    assert_fails(&jpp(&["grasp", "--object-cloud", "missing.ply"]), "missing.ply");
    let few = dir.path().join("few.ply");
    jpp_server::cloud_io::write_ply(&few, &[nalgebra::Point3::new(0.5, 0.0, 0.0); 20]).unwrap();
    assert_fails(
        &jpp(&["grasp", "--object-cloud", few.to_str().unwrap(), "--models", dir.path().to_str().unwrap()]),
        "grasp_prior.json",
    );
    assert_fails(&jpp(&["grasp", "--object-cloud", few.to_str().unwrap(), "--samples", "0"]), "--samples");
}

fn plan_args(task: &str, extra: &[&str]) -> Vec<String> {
    plan_args_on("0.25,0.1,0.75,0.6,0", task, extra)
}

fn plan_args_on(table: &str, task: &str, extra: &[&str]) -> Vec<String> {
    let dir = repo().join("assets/scenes/pick_place");
    let f = |n: &str| dir.join(n).display().to_string();
    let mut v: Vec<String> = vec![
        "plan".into(),
        "--object-cloud".into(),
        f("object.ply"),
        "--place-cloud".into(),
        f("place.ply"),
        "--grasp-cloud".into(),
        f("grasp.ply"),
        "--table".into(),
        table.into(),
        "--task".into(),
        task.into(),
    ];
    v.extend(extra.iter().map(|s| s.to_string()));
    v
}

#[test]
fn plan_prints_a_plan_and_writes_json_and_png() {
    let dir = tempfile::tempdir().unwrap();
    let (json_path, png_path) = (dir.path().join("plan.json"), dir.path().join("plan.png"));
    let args = plan_args(
        "target:0.45,0.3,0.09,0",
        &["--out", json_path.to_str().unwrap(), "--png", png_path.to_str().unwrap(), "--planner", "sequential"],
    );
    let out = jpp(&args.iter().map(String::as_str).collect::<Vec<_>>());
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let j = json(&out);
    assert_eq!(j["status"], "success", "{}", j["reason"]);
    assert_eq!(j["planner"], "sequential");
    let written: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json_path).unwrap()).unwrap();
    assert_eq!(written, j);
    let segments: Vec<&str> =
        j["trajectory"].as_array().unwrap().iter().map(|s| s["segment"].as_str().unwrap()).collect();
    assert_eq!(segments, ["to_pregrasp", "approach", "lift", "transfer", "descend", "retreat"]);
    let png = std::fs::read(&png_path).unwrap();
    assert_eq!(&png[1..4], b"PNG");
}

#[test]
fn plan_misuse_exits_non_zero_with_a_reason() {
    let bad = |task: &str, extra: &[&str], needle: &str| {
        let args = plan_args(task, extra);
        assert_fails(&jpp(&args.iter().map(String::as_str).collect::<Vec<_>>()), needle);
    };
    bad("target:1,2", &[], "target takes 4 finite numbers, got 2");
    bad("fly:1", &[], "unknown task \"fly\"");
    bad("inline:0.5,x,0", &[], "\"x\" is not a number");
    bad("pack", &["--planner", "greedy"], "unknown planner 'greedy'");
    let args = plan_args_on("0.75,0.1,0.25,0.6,0", "pack", &[]);
    assert_fails(&jpp(&args.iter().map(String::as_str).collect::<Vec<_>>()), "table must be finite with min < max");
    let args = plan_args_on("0.25,0.1,0.75", "pack", &[]);
    assert_fails(
        &jpp(&args.iter().map(String::as_str).collect::<Vec<_>>()),
        "--table takes X0,Y0,X1,Y1,Z (5 numbers), got 3",
    );
    bad("pack", &["--base", "1,2"], "--base takes X,Y,Z,YAW");
    // A number that is not finite is named, not counted ("got 4" of 4).
    bad("target:1,2,nan,0", &[], "target takes 4 finite numbers, got NaN");
    bad("pack", &["--base", "0,0,0,inf"], "got [0.0, 0.0, 0.0, inf]");
}
