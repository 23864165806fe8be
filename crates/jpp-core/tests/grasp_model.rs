//! The shipped grasp networks in tract: equal to PyTorch's outputs on the
//! saved reference, gradients equal to central differences, mixtures
//! that sample and score consistently, and clear errors for bad files.
#![allow(clippy::unwrap_used)]

use std::path::Path;

use jpp_core::Error;
use jpp_core::grasp::{CONFIG_DIM, GraspModel, VOXELS, VoxelGrid, voxelize_in};
use jpp_core::grasp::{GraspConfig, Mixture, ObjectFrame};
use nalgebra::{Isometry3, Point3, Vector3};
use rand::SeedableRng;
use rand::rngs::Xoshiro256PlusPlus;

fn models() -> &'static Path {
    Box::leak(Path::new(env!("CARGO_MANIFEST_DIR")).join("../../models").into_boxed_path())
}

fn reference() -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(models().join("grasp_reference.json")).unwrap()).unwrap()
}

fn floats(v: &serde_json::Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .flat_map(|x| if x.is_array() { floats(x) } else { vec![x.as_f64().unwrap()] })
        .collect()
}

fn reference_grid(r: &serde_json::Value) -> VoxelGrid {
    let mut occupancy = vec![0.0f32; VOXELS.pow(3)];
    for i in r["voxels_nonzero"].as_array().unwrap() {
        occupancy[i.as_u64().unwrap() as usize] = 1.0;
    }
    let e = floats(&r["extent"]);
    let frame = ObjectFrame { pose: Isometry3::identity(), extent: Vector3::new(e[0], e[1], e[2]) };
    VoxelGrid { frame, occupancy, inside: 0, outside: 0 }
}

fn close(a: &[f64], b: &[f64], tol: f64, what: &str) {
    assert_eq!(a.len(), b.len(), "{what}");
    for (i, (x, y)) in a.iter().zip(b).enumerate() {
        assert!((x - y).abs() <= tol * (1.0 + y.abs()), "{what}[{i}]: tract {x} vs torch {y}");
    }
}

#[test]
fn tract_reproduces_the_pytorch_reference_outputs() {
    let m = GraspModel::bundled().unwrap();
    let r = reference();
    let enc = m.encode(&reference_grid(&r)).unwrap();
    let feats: Vec<f64> = enc.features.iter().map(|&f| f as f64).collect();
    close(&feats, &floats(&r["features"]), 1e-4, "features");
    let g = floats(&r["grasps"]);
    let configs: Vec<[f64; CONFIG_DIM]> = g.chunks(CONFIG_DIM).map(|c| std::array::from_fn(|i| c[i])).collect();
    let out = m.head(&enc, &configs).unwrap();
    close(&out.iter().map(|o| o.logit).collect::<Vec<_>>(), &floats(&r["logit"]), 1e-4, "logit");
    close(&out.iter().flat_map(|o| o.grad).collect::<Vec<_>>(), &floats(&r["grad"]), 1e-4, "grad");
    let raw: Vec<f64> = m.prior_raw(&enc).unwrap().iter().map(|&v| v as f64).collect();
    close(&raw, &floats(&r["mixture"]), 1e-4, "mixture");
    // The mixture built from the raw output (Cholesky unpacking,
    // de-normalisation) against torch.distributions on the same numbers.
    let mix = m.prior(&enc).unwrap();
    let want = floats(&r["mixture_log_density"]);
    let got: Vec<f64> = configs.iter().take(want.len()).map(|c| mix.log_density(c)).collect();
    close(&got, &want, 1e-4, "mixture log-density");
}

#[test]
fn head_gradients_match_central_differences() {
    let m = GraspModel::bundled().unwrap();
    let r = reference();
    let enc = m.encode(&reference_grid(&r)).unwrap();
    let g = floats(&r["grasps"]);
    let configs: Vec<[f64; CONFIG_DIM]> =
        g.chunks(CONFIG_DIM).take(16).map(|c| std::array::from_fn(|i| c[i])).collect();
    let base = m.head(&enc, &configs).unwrap();
    // All ± perturbations of all grasps in one batched call.
    // The network runs in f32: a logit carries ~1e-6 of rounding, so a
    // central difference over 2h = 6e-4 is good to ~2e-3; ReLU kinks inside
    // ±h are skipped below.
    let h = 3e-4;
    let mut batch = Vec::new();
    for c in &configs {
        for k in 0..CONFIG_DIM {
            for s in [h, -h] {
                let mut x = *c;
                x[k] += s;
                batch.push(x);
            }
        }
    }
    let out = m.head(&enc, &batch).unwrap();
    let (mut worst, mut checked) = (0.0f64, 0);
    for (i, b) in base.iter().enumerate() {
        for k in 0..CONFIG_DIM {
            let (p, q) = (out[(i * CONFIG_DIM + k) * 2], out[(i * CONFIG_DIM + k) * 2 + 1]);
            let fd = (p.logit - q.logit) / (2.0 * h);
            // A ReLU switching inside ±h breaks the difference quotient:
            // skip the entries whose two one-sided slopes disagree.
            let (right, left) = ((p.logit - b.logit) / h, (b.logit - q.logit) / h);
            if (right - left).abs() > 1e-2 * (1.0 + fd.abs()) {
                continue;
            }
            worst = worst.max((fd - b.grad[k]).abs() / (1.0 + b.grad[k].abs()));
            checked += 1;
        }
    }
    println!("{checked} of 160 entries smooth, worst relative error {worst:.2e}");
    assert!(checked >= 150, "only {checked} of 160 entries were smooth");
    assert!(worst < 1e-2, "worst relative error {worst}");
    // ln P(success) and its gradient: against central differences of
    // ln P itself over the same perturbations (the smooth entries).
    let (mut worst_ln, mut checked_ln) = (0.0f64, 0);
    for (i, b) in base.iter().enumerate() {
        assert!((b.log_success() - b.probability().ln()).abs() < 1e-12);
        for k in 0..CONFIG_DIM {
            let (p, q) = (out[(i * CONFIG_DIM + k) * 2], out[(i * CONFIG_DIM + k) * 2 + 1]);
            let (right, left) = ((p.logit - b.logit) / h, (b.logit - q.logit) / h);
            if (right - left).abs() > 1e-2 * (1.0 + right.abs()) {
                continue;
            }
            let fd = (p.log_success() - q.log_success()) / (2.0 * h);
            let g = b.log_success_grad()[k];
            worst_ln = worst_ln.max((fd - g).abs() / (1.0 + g.abs()));
            checked_ln += 1;
        }
    }
    assert!(checked_ln >= 150 && worst_ln < 1e-2, "ln P: {checked_ln} checked, worst relative error {worst_ln}");
}

#[test]
fn the_prior_samples_what_it_scores() {
    let m = GraspModel::bundled().unwrap();
    let r = reference();
    let enc = m.encode(&reference_grid(&r)).unwrap();
    let mix = m.prior(&enc).unwrap();
    assert!((mix.weights().iter().sum::<f64>() - 1.0).abs() < 1e-9);
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(3);
    let xs = mix.sample(&mut rng, 4000);
    // The sample mean approaches the mixture mean (weights × means).
    let mean: Vec<f64> = (0..CONFIG_DIM).map(|i| xs.iter().map(|x| x[i]).sum::<f64>() / xs.len() as f64).collect();
    for i in 0..CONFIG_DIM {
        let want: f64 = mix.weights().iter().zip(mix.means()).map(|(w, m)| w * m[i]).sum();
        let spread = (xs.iter().map(|x| (x[i] - mean[i]).powi(2)).sum::<f64>() / xs.len() as f64).sqrt();
        assert!((mean[i] - want).abs() < 5.0 * spread / (xs.len() as f64).sqrt() + 1e-9, "dim {i}");
    }
    // Samples are likelier than points far from every mode.
    let typical = xs.iter().take(200).map(|x| mix.log_density(x)).sum::<f64>() / 200.0;
    let far = mix.log_density(&[5.0; CONFIG_DIM]);
    assert!(typical > far + 10.0, "{typical} vs {far}");
    // Modes are the component means, heaviest first; each is a valid grasp.
    let modes = mix.modes();
    assert!(modes.windows(2).all(|w| w[0].0 >= w[1].0));
    for (_, x) in &modes {
        GraspConfig::from_vector(x).unwrap();
    }
    // Deterministic for a seed.
    assert_eq!(mix.sample(&mut Xoshiro256PlusPlus::seed_from_u64(3), 5), xs[..5]);
}

#[test]
fn an_encoding_of_a_real_cloud_runs_end_to_end() {
    let m = GraspModel::bundled().unwrap();
    let pts: Vec<Point3<f64>> = (0..400)
        .map(|i| {
            let a = i as f64 * 0.1;
            Point3::new(0.5 + 0.033 * a.cos(), 0.033 * a.sin(), 0.1 * (i as f64 / 400.0))
        })
        .collect();
    let frame = ObjectFrame::from_cloud(&pts).unwrap();
    let enc = m.encode(&voxelize_in(&pts, &frame)).unwrap();
    assert_eq!(enc.features.len(), m.feature_len());
    let mix = m.prior(&enc).unwrap();
    let xs = mix.sample(&mut Xoshiro256PlusPlus::seed_from_u64(1), 64);
    let out = m.head(&enc, &xs).unwrap();
    assert_eq!(out.len(), 64);
    assert!(out.iter().all(|o| o.logit.is_finite() && o.grad.iter().all(|g| g.is_finite())));
    assert!(m.head(&enc, &[]).unwrap().is_empty());
    // Past one run's batch the head goes on in another: every grasp scored,
    // the second run's as a batch of their own scores them.
    let many: Vec<_> = xs.iter().cycle().take(jpp_core::grasp::model::HEAD_BATCH + 5).copied().collect();
    let all = m.head(&enc, &many).unwrap();
    assert_eq!(all.len(), many.len());
    let tail = m.head(&enc, &many[jpp_core::grasp::model::HEAD_BATCH..]).unwrap();
    for (a, b) in all[jpp_core::grasp::model::HEAD_BATCH..].iter().zip(&tail) {
        assert!((a.logit - b.logit).abs() < 1e-5, "{} vs {}", a.logit, b.logit);
    }
}

#[test]
fn missing_or_corrupt_model_files_fail_at_load() {
    let dir = tempfile::tempdir().unwrap();
    for f in ["grasp_encoder.onnx", "grasp_head.onnx", "grasp_prior.onnx", "grasp_prior.json"] {
        std::fs::copy(models().join(f), dir.path().join(f)).unwrap();
    }
    GraspModel::load(dir.path()).unwrap();
    std::fs::write(dir.path().join("grasp_head.onnx"), b"not a protobuf at all").unwrap();
    let e = GraspModel::load(dir.path()).unwrap_err();
    assert!(matches!(&e, Error::Model { file, .. } if file.ends_with("grasp_head.onnx")), "{e}");
    std::fs::remove_file(dir.path().join("grasp_head.onnx")).unwrap();
    let e = GraspModel::load(dir.path()).unwrap_err();
    assert!(e.to_string().contains("no such file"), "{e}");
    // The encoder in the head's place: loads as ONNX, fails the shape check.
    std::fs::copy(models().join("grasp_encoder.onnx"), dir.path().join("grasp_head.onnx")).unwrap();
    assert!(GraspModel::load(dir.path()).is_err());
    // The head exported with a fixed batch of 1 (the shipped one's batch
    // dimension pinned to 1): it runs one grasp, but the planner batches
    // them, so it is refused at load, naming the batch.
    {
        use prost::Message;
        use tract_onnx::pb::{ModelProto, tensor_shape_proto::dimension::Value as Dim, type_proto::Value as Type};
        let mut head = ModelProto::decode(std::fs::read(models().join("grasp_head.onnx")).unwrap().as_slice()).unwrap();
        let graph = head.graph.as_mut().unwrap();
        let mut pinned = 0;
        for v in graph.input.iter_mut().chain(graph.output.iter_mut()) {
            let Some(Type::TensorType(t)) = v.r#type.as_mut().and_then(|t| t.value.as_mut()) else { continue };
            if let Some(d) = t.shape.as_mut().and_then(|s| s.dim.first_mut()) {
                d.value = Some(Dim::DimValue(1));
                pinned += 1;
            }
        }
        assert_eq!(pinned, 4, "two inputs and two outputs");
        std::fs::write(dir.path().join("grasp_head.onnx"), head.encode_to_vec()).unwrap();
        let e = GraspModel::load(dir.path()).unwrap_err();
        assert!(e.to_string().contains("does not take a batch of 2 grasps"), "{e}");
        // A graph output that no node produces: tract's reader panics on
        // it; the load says the file is bad, and which output.
        let mut head = ModelProto::decode(std::fs::read(models().join("grasp_head.onnx")).unwrap().as_slice()).unwrap();
        head.graph.as_mut().unwrap().output[0].name = "made_by_no_node".into();
        std::fs::write(dir.path().join("grasp_head.onnx"), head.encode_to_vec()).unwrap();
        let e = GraspModel::load(dir.path()).unwrap_err();
        assert!(matches!(&e, Error::Model { file, .. } if file.ends_with("grasp_head.onnx")), "{e}");
        assert!(e.to_string().contains("\"made_by_no_node\" is made by no node"), "{e}");
        std::fs::copy(models().join("grasp_head.onnx"), dir.path().join("grasp_head.onnx")).unwrap();
        GraspModel::load(dir.path()).unwrap();
    }
    std::fs::write(dir.path().join("grasp_prior.json"), "{\"components\": 0}").unwrap();
    let e = GraspModel::load(dir.path()).unwrap_err();
    assert!(e.to_string().contains("components"), "{e}");
    // A prior file of networks made for another configuration or another
    // voxel grid is refused, naming what differs; without the keys (an
    // older file) it loads.
    let meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(models().join("grasp_prior.json")).unwrap()).unwrap();
    assert_eq!(meta["grid"], serde_json::json!({"cells": 32, "side_m": 0.32}), "the shipped file says its grid");
    let with = |key: &str, value: Option<serde_json::Value>| {
        let mut m = meta.clone();
        match value {
            Some(v) => m[key] = v,
            None => {
                m.as_object_mut().unwrap().remove(key);
            }
        }
        std::fs::write(dir.path().join("grasp_prior.json"), m.to_string()).unwrap();
        GraspModel::load(dir.path())
    };
    for (key, value, says) in [
        ("dim", serde_json::json!(9), "'dim' is 9"),
        ("grid", serde_json::json!({"cells": 64, "side_m": 0.32}), "32 cells a side over 0.32 m"),
        ("grid", serde_json::json!({"cells": 32, "side_m": 0.16}), "'grid' is"),
        ("grid", serde_json::json!("32"), "'grid' is"),
    ] {
        let e = with(key, Some(value)).unwrap_err();
        assert!(matches!(&e, Error::Model { file, .. } if file.ends_with("grasp_prior.json")), "{e}");
        assert!(e.to_string().contains(says), "{key}: {e}");
    }
    with("grid", None).unwrap();
    with("dim", None).unwrap();
    // The networks' CRC-32s: the shipped meta has them, and they are the
    // files' (zlib's CRC-32, as the trainer writes it, computed here
    // bit by bit as a reference).
    let crc = |bytes: &[u8]| {
        let mut c = !0u32;
        for &b in bytes {
            c ^= b as u32;
            for _ in 0..8 {
                c = if c & 1 == 1 { (c >> 1) ^ 0xedb8_8320 } else { c >> 1 };
            }
        }
        !c
    };
    for f in ["grasp_encoder.onnx", "grasp_head.onnx", "grasp_prior.onnx"] {
        let want = format!("{:08x}", crc(&std::fs::read(models().join(f)).unwrap()));
        assert_eq!(meta["onnx_crc32"][f], serde_json::json!(want), "{f}");
    }
    // A sound network of another run in the head's place (the shipped
    // head with one float weight changed: it loads and runs, but is not the
    // network the meta was written with) is refused, naming the head.
    {
        use prost::Message;
        let mut head =
            tract_onnx::pb::ModelProto::decode(std::fs::read(models().join("grasp_head.onnx")).unwrap().as_slice())
                .unwrap();
        let w = head
            .graph
            .as_mut()
            .unwrap()
            .initializer
            .iter_mut()
            .find(|t| t.data_type == 1 && !t.raw_data.is_empty())
            .unwrap();
        w.raw_data[0] ^= 1;
        std::fs::write(dir.path().join("grasp_head.onnx"), head.encode_to_vec()).unwrap();
        let e = with("onnx_crc32", Some(meta["onnx_crc32"].clone())).unwrap_err();
        assert!(matches!(&e, Error::Model { file, .. } if file.ends_with("grasp_head.onnx")), "{e}");
        assert!(e.to_string().contains("different training runs"), "{e}");
        // A meta without the sums (written before them) takes it as it is;
        // one whose sums miss a file, or are not 8 hex digits, is refused.
        with("onnx_crc32", None).unwrap();
        std::fs::copy(models().join("grasp_head.onnx"), dir.path().join("grasp_head.onnx")).unwrap();
        for sums in [
            serde_json::json!({"grasp_encoder.onnx": meta["onnx_crc32"]["grasp_encoder.onnx"]}),
            serde_json::json!({"grasp_encoder.onnx": "cc28", "grasp_head.onnx": "x", "grasp_prior.onnx": 1}),
        ] {
            let e = with("onnx_crc32", Some(sums)).unwrap_err();
            assert!(matches!(&e, Error::Model { file, .. } if file.ends_with("grasp_prior.json")), "{e}");
            assert!(e.to_string().contains("'onnx_crc32' has no CRC-32"), "{e}");
        }
        with("onnx_crc32", Some(meta["onnx_crc32"].clone())).unwrap();
    }
}

#[test]
fn a_mixture_built_by_hand_is_checked() {
    let m = GraspModel::bundled().unwrap();
    let enc = m.encode(&reference_grid(&reference())).unwrap();
    let mix = m.prior(&enc).unwrap();
    // Features that are not numbers: an error naming the prior's file, not
    // a mixture (the network's ReLUs would turn the NaN into zeros).
    let nan = jpp_core::grasp::model::Encoding { features: vec![f32::NAN; enc.features.len()], ..enc.clone() };
    let e = m.prior(&nan).unwrap_err();
    assert!(e.to_string().contains("grasp_prior.onnx") && e.to_string().contains("not finite"), "{e}");
    let (w, mu, l) = (mix.weights().to_vec(), mix.means().to_vec(), mix.chol().to_vec());
    let again = Mixture::new(w.clone(), mu.clone(), l.clone()).unwrap();
    let x = mix.means()[0].as_slice().try_into().unwrap();
    assert_eq!(again.log_density(&x), mix.log_density(&x));
    let short = nalgebra::DVector::zeros(CONFIG_DIM - 1);
    // An entry above the diagonal: the density (which solves with the lower
    // triangle) and the sampler (which multiplies by the whole) would differ.
    let mut upper = l.clone();
    upper[0][(0, 2)] = 0.5;
    let mut halved = w.clone();
    halved[0] *= 0.5;
    for (bad, what) in [
        (Mixture::new(vec![], vec![], vec![]), "at least one"),
        (Mixture::new(w.clone(), mu[..1].to_vec(), l.clone()), "as many"),
        (Mixture::new(halved, mu.clone(), l.clone()), "sum to 1"),
        (Mixture::new(w.clone(), vec![short; w.len()], l.clone()), "mean 0"),
        (
            Mixture::new(w.clone(), mu.clone(), vec![nalgebra::DMatrix::zeros(CONFIG_DIM, CONFIG_DIM); w.len()]),
            "factor 0",
        ),
        (Mixture::new(w.clone(), mu.clone(), upper.clone()), "lower-triangular"),
    ] {
        let e = bad.unwrap_err();
        assert!(e.to_string().contains(what), "{what}: {e}");
    }
}

#[test]
fn mixture_log_density_gradient_matches_central_differences() {
    let m = GraspModel::bundled().unwrap();
    let r = reference();
    let enc = m.encode(&reference_grid(&r)).unwrap();
    let mix = m.prior(&enc).unwrap();
    let g = floats(&r["grasps"]);
    for c in g.chunks(CONFIG_DIM).take(8) {
        let x: [f64; CONFIG_DIM] = std::array::from_fn(|i| c[i]);
        let (v, grad) = mix.log_density_grad(&x);
        assert!((v - mix.log_density(&x)).abs() < 1e-9 * (1.0 + v.abs()));
        let h = 1e-6;
        for i in 0..CONFIG_DIM {
            let (mut a, mut b) = (x, x);
            a[i] += h;
            b[i] -= h;
            let fd = (mix.log_density(&a) - mix.log_density(&b)) / (2.0 * h);
            assert!((fd - grad[i]).abs() < 1e-4 * (1.0 + fd.abs()), "component {i}: fd {fd} vs {}", grad[i]);
        }
    }
}
