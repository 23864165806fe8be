//! The `jpp-sim` binary: JSON in, JSON out, one-line errors.
#![allow(clippy::unwrap_used)]

use std::path::Path;
use std::process::Command;

use serde_json::Value;

fn jpp_sim(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_jpp-sim")).args(args).output().unwrap();
    (out.status.success(), String::from_utf8(out.stdout).unwrap(), String::from_utf8(out.stderr).unwrap())
}

fn ply_vertices(path: &Path) -> usize {
    let bytes = std::fs::read(path).unwrap();
    let head = String::from_utf8_lossy(&bytes[..bytes.len().min(400)]).to_string();
    let n: usize = head.lines().find_map(|l| l.strip_prefix("element vertex ")).unwrap().trim().parse().unwrap();
    let body = bytes.len() - (head.find("end_header\n").unwrap() + "end_header\n".len());
    assert_eq!(body, n * 12, "{}", path.display());
    n
}

#[test]
fn scene_render_label_execute_round_trip() {
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("scene.json");
    let (ok, out, err) = jpp_sim(&["scene", "--seed", "4", "--place-clutter", "4", "-o", scene.to_str().unwrap()]);
    assert!(ok, "{err}");
    let v: Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["objects"], 5);

    let views = dir.path().join("views");
    let (ok, out, err) = jpp_sim(&["render", "--scene", scene.to_str().unwrap(), "--out", views.to_str().unwrap()]);
    assert!(ok, "{err}");
    let v: Value = serde_json::from_str(&out).unwrap();
    let views_json = v.as_array().unwrap();
    assert_eq!(views_json.len(), 2, "one view per table");
    for view in views_json {
        let d = Path::new(view["dir"].as_str().unwrap());
        assert!(d.join("depth.png").exists() && d.join("camera.json").exists());
        assert_eq!(ply_vertices(&d.join("environment.ply")) as u64, view["environment_points"].as_u64().unwrap());
        for (id, n) in view["object_points"].as_object().unwrap() {
            assert_eq!(ply_vertices(&d.join(format!("{id}.ply"))) as u64, n.as_u64().unwrap());
        }
    }
    let pick = &views_json.iter().find(|v| v["view"] == "pick").unwrap()["object_points"];
    assert!(pick["target"].as_u64().unwrap() > 100, "the pick view sees the target: {pick}");

    let req = dir.path().join("label.json");
    std::fs::write(
        &req,
        // Side grasps from +x, pinching along y: palm face 4 cm from the
        // can's axis, and 22 cm (out of reach); then the first again. At
        // 7 cm up the palm (6.2 cm in radius) clears the table.
        r#"{"object": "soup_can", "grasps": [
            {"palm": {"position": [0.115, 0.0, 0.07], "orientation": [0.0, 0.7071067811865476, 0.7071067811865476, 0.0]}},
            {"palm": {"position": [0.3, 0.0, 0.07], "orientation": [0.0, 0.7071067811865476, 0.7071067811865476, 0.0]}},
            {"palm": {"position": [0.115, 0.0, 0.07], "orientation": [0.0, 0.7071067811865476, 0.7071067811865476, 0.0]}}]}"#,
    )
    .unwrap();
    let (ok, out, err) = jpp_sim(&["label", req.to_str().unwrap()]);
    assert!(ok, "{err}");
    let v: Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v[0]["success"], true, "{out}");
    assert_eq!(v[1]["success"], false, "{out}");
    // The same grasp twice is executed with two draws of the palm's noise,
    // not one shared error: the physics ends differently.
    assert_ne!(v[0], v[2], "{out}");
}

#[test]
fn bad_input_gives_one_line_errors() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.json");
    std::fs::write(&bad, "{ not json").unwrap();
    for args in [
        vec!["label", bad.to_str().unwrap()],
        vec!["render", "--scene", bad.to_str().unwrap(), "--out", dir.path().to_str().unwrap()],
        vec!["execute", "--scene", "missing.json", "--plan", bad.to_str().unwrap()],
    ] {
        let (ok, _, err) = jpp_sim(&args);
        assert!(!ok);
        assert!(err.starts_with("error: ") && err.trim_end().lines().count() == 1, "{err}");
    }
    let req = dir.path().join("label.json");
    std::fs::write(&req, r#"{"object": "unobtainium", "grasps": []}"#).unwrap();
    let (ok, _, err) = jpp_sim(&["label", req.to_str().unwrap()]);
    assert!(!ok && err.contains("no object \"unobtainium\""), "{err}");
}

#[test]
fn the_physics_settings_file_reaches_the_labeller_and_is_checked() {
    let dir = tempfile::tempdir().unwrap();
    let params = dir.path().join("params.json");
    // Fields left out keep their defaults.
    std::fs::write(&params, r#"{"flex_torque": 0.4}"#).unwrap();
    let out_dir = dir.path().join("data");
    let (ok, out, err) = jpp_sim(&[
        "dataset",
        "--objects",
        "1",
        "--views",
        "1",
        "--grasps",
        "2",
        "--params",
        params.to_str().unwrap(),
        "--out",
        out_dir.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    let v: Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["labelling"]["params"]["flex_torque"], 0.4, "{out}");
    assert_eq!(v["labelling"]["params"]["distal_torque"], 0.3, "{out}");
    assert_eq!(v["config"]["params"]["flex_torque"], 0.4, "{out}");
    // The bundled hand-made plan executes with the defaults (an empty
    // file is the defaults), and not with fingers too weak to squeeze.
    let bundled = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/scenes/pick_place");
    let (scene, plan) = (bundled.join("scene.json"), bundled.join("plan.json"));
    let execute = |settings: &str| {
        std::fs::write(&params, settings).unwrap();
        let (s, p, f) = (scene.to_str().unwrap(), plan.to_str().unwrap(), params.to_str().unwrap());
        let (ok, out, err) = jpp_sim(&["execute", "--scene", s, "--plan", p, "--params", f]);
        assert!(ok, "{err}");
        serde_json::from_str::<Value>(&out).unwrap()
    };
    let (defaults, weak) = (execute("{}"), execute(r#"{"flex_torque": 0.001}"#));
    assert_eq!(defaults["success"], true, "{defaults}");
    assert_eq!(weak["grasp"]["success"], false, "{weak}");
    // A setting rapier cannot work with is refused, by name, in one line.
    std::fs::write(&params, r#"{"flex_torque": -1.0}"#).unwrap();
    for args in [
        vec!["dataset", "--objects", "1", "--params", params.to_str().unwrap(), "--out", out_dir.to_str().unwrap()],
        vec![
            "execute",
            "--scene",
            scene.to_str().unwrap(),
            "--plan",
            plan.to_str().unwrap(),
            "--params",
            params.to_str().unwrap(),
        ],
    ] {
        let (ok, _, err) = jpp_sim(&args);
        assert!(!ok && err.starts_with("error: ") && err.contains("flex_torque"), "{err}");
        assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    }
}

#[test]
fn objects_lists_the_library_by_split() {
    let (ok, out, _) = jpp_sim(&["objects", "--split", "test"]);
    assert!(ok);
    let lines: Vec<Value> = out.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert!(lines.len() >= 20);
    assert!(lines.iter().all(|l| l["split"] == "test"));
}
