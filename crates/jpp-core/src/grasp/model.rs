//! The grasp networks, run by tract: an encoder (voxels → features, once
//! per object, a fixed batch-1 plan), a head (features + grasp
//! configurations → logit and its gradient, batched) and an MDN prior
//! (features + object size → a Gaussian mixture over configurations).
//!
//! Files (`models/` by default): `grasp_encoder.onnx`, `grasp_head.onnx`,
//! `grasp_prior.onnx` and `grasp_prior.json` (mixture layout and the
//! normalisation of configurations), made by `training/train_grasp.py`.
//! Everything is checked when the model is loaded: a missing, corrupt or
//! mis-shaped file is an error then, not at the first plan, and so is a
//! network of another training run than its `grasp_prior.json` (the CRC-32s
//! in its `onnx_crc32`).

use std::path::{Path, PathBuf};
use std::sync::Arc;

use nalgebra::{DMatrix, DVector};
use rand::RngExt;
use tract_onnx::prelude::*;

use super::config::{CONFIG_DIM, GraspConfig};
use super::voxel::{GRID_SIDE, VOXELS, VoxelGrid};
use crate::{Error, Result};

type Plan = Arc<TypedRunnableModel>;

/// The object's encoding: what the head and the prior condition on.
#[derive(Clone, Debug, PartialEq)]
pub struct Encoding {
    /// Encoder features.
    pub features: Vec<f32>,
    /// Size of the object's cloud box in its frame (metres).
    pub extent: [f32; 3],
}

/// The head's answer for one grasp.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HeadOutput {
    /// Logit of P(success).
    pub logit: f64,
    /// d logit / d configuration.
    pub grad: [f64; CONFIG_DIM],
}

impl HeadOutput {
    /// ln P(success) = ln σ(logit), computed stably.
    pub fn log_success(&self) -> f64 {
        let l = self.logit;
        if l >= 0.0 { -(-l).exp().ln_1p() } else { l - l.exp().ln_1p() }
    }

    /// d ln P(success) / d configuration = (1 − σ(logit)) · d logit / d configuration.
    pub fn log_success_grad(&self) -> [f64; CONFIG_DIM] {
        let s = 1.0 / (1.0 + (-self.logit).exp());
        self.grad.map(|g| (1.0 - s) * g)
    }

    /// P(success).
    pub fn probability(&self) -> f64 {
        1.0 / (1.0 + (-self.logit).exp())
    }
}

/// A Gaussian mixture over grasp configurations (the MDN's output), in
/// configuration space. Built by [`GraspModel::prior`], or checked by
/// [`Mixture::new`].
#[derive(Clone, Debug)]
pub struct Mixture {
    weights: Vec<f64>,
    means: Vec<DVector<f64>>,
    chol: Vec<DMatrix<f64>>,
}

impl Mixture {
    /// A mixture of `weights.len()` components: weights finite, ≥ 0 and
    /// summing to 1 (within 1e-6), means of [`CONFIG_DIM`] and
    /// lower-triangular Cholesky factors of the covariances,
    /// [`CONFIG_DIM`] square with a finite, non-zero diagonal.
    pub fn new(weights: Vec<f64>, means: Vec<DVector<f64>>, chol: Vec<DMatrix<f64>>) -> Result<Self> {
        let bad = |m: String| Err(Error::InvalidInput(format!("grasp mixture: {m}")));
        let k = weights.len();
        if k == 0 || means.len() != k || chol.len() != k {
            return bad(format!(
                "{k} weights, {} means and {} factors (at least one each, as many)",
                means.len(),
                chol.len()
            ));
        }
        let sum: f64 = weights.iter().sum();
        if weights.iter().any(|w| !(w.is_finite() && *w >= 0.0)) || (sum - 1.0).abs() > 1e-6 {
            return bad(format!("weights must be ≥ 0 and sum to 1, got {weights:?}"));
        }
        for (i, (m, l)) in means.iter().zip(&chol).enumerate() {
            if m.len() != CONFIG_DIM || m.iter().any(|v| !v.is_finite()) {
                return bad(format!("mean {i} must be {CONFIG_DIM} finite numbers"));
            }
            // (Lower-triangular: the density solves with its lower triangle
            // and sampling multiplies by the whole matrix, which would
            // disagree about any entry above the diagonal.)
            if l.shape() != (CONFIG_DIM, CONFIG_DIM)
                || l.iter().any(|v| !v.is_finite())
                || (0..CONFIG_DIM).any(|d| l[(d, d)] == 0.0)
                || (0..CONFIG_DIM).any(|r| (r + 1..CONFIG_DIM).any(|c| l[(r, c)] != 0.0))
            {
                return bad(format!(
                    "factor {i} must be {CONFIG_DIM} × {CONFIG_DIM}, finite, lower-triangular, with a non-zero diagonal"
                ));
            }
        }
        Ok(Self { weights, means, chol })
    }

    /// Component weights (summing to 1).
    pub fn weights(&self) -> &[f64] {
        &self.weights
    }

    /// Component means.
    pub fn means(&self) -> &[DVector<f64>] {
        &self.means
    }

    /// Lower-triangular Cholesky factors of the component covariances.
    pub fn chol(&self) -> &[DMatrix<f64>] {
        &self.chol
    }

    /// `n` samples, drawn with `rng`.
    pub fn sample<R: rand::Rng>(&self, rng: &mut R, n: usize) -> Vec<[f64; CONFIG_DIM]> {
        (0..n)
            .map(|_| {
                let u: f64 = rng.random();
                let mut acc = 0.0;
                let mut k = self.weights.len() - 1;
                for (i, w) in self.weights.iter().enumerate() {
                    acc += w;
                    if u < acc {
                        k = i;
                        break;
                    }
                }
                let eps = DVector::from_iterator(CONFIG_DIM, (0..CONFIG_DIM).map(|_| standard_normal(rng)));
                let x = &self.means[k] + &self.chol[k] * eps;
                std::array::from_fn(|i| x[i])
            })
            .collect()
    }

    /// `n` samples made into valid grasps: axes orthonormalised
    /// ([`GraspConfig::from_vector`]) and the preshape clamped into
    /// `preshape` (the hand's limits); degenerate samples are dropped. Score
    /// these, not the raw samples: they are what the hand will execute and
    /// what the classifier was trained on.
    /// (Limits the wrong way round clamp to the upper one.)
    pub fn sample_grasps<R: rand::Rng>(&self, rng: &mut R, n: usize, preshape: [f64; 2]) -> Vec<GraspConfig> {
        self.sample(rng, n)
            .iter()
            .filter_map(|x| GraspConfig::from_vector(x).ok())
            .map(|mut g| {
                g.preshape = g.preshape.max(preshape[0]).min(preshape[1]);
                g
            })
            .collect()
    }

    /// Log-density at `x`.
    pub fn log_density(&self, x: &[f64; CONFIG_DIM]) -> f64 {
        let x = DVector::from_column_slice(x);
        let terms: Vec<f64> = (0..self.weights.len())
            .map(|k| {
                let l = &self.chol[k];
                let d = &x - &self.means[k];
                let z =
                    l.solve_lower_triangular(&d).unwrap_or_else(|| DVector::from_element(CONFIG_DIM, f64::INFINITY));
                let log_det: f64 = (0..CONFIG_DIM).map(|i| l[(i, i)].abs().ln()).sum();
                self.weights[k].ln()
                    - 0.5 * z.norm_squared()
                    - log_det
                    - 0.5 * CONFIG_DIM as f64 * (2.0 * std::f64::consts::PI).ln()
            })
            .collect();
        let m = terms.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        if m == f64::NEG_INFINITY {
            return m;
        }
        m + terms.iter().map(|t| (t - m).exp()).sum::<f64>().ln()
    }

    /// Log-density at `x` and its gradient: `−Σ_k r_k Σ_k⁻¹ (x − μ_k)` with
    /// `r_k` the components' responsibilities.
    pub fn log_density_grad(&self, x: &[f64; CONFIG_DIM]) -> (f64, [f64; CONFIG_DIM]) {
        let xv = DVector::from_column_slice(x);
        let mut terms = Vec::with_capacity(self.weights.len());
        let mut dirs = Vec::with_capacity(self.weights.len());
        for k in 0..self.weights.len() {
            let l = &self.chol[k];
            let d = &xv - &self.means[k];
            let Some(z) = l.solve_lower_triangular(&d) else {
                terms.push(f64::NEG_INFINITY);
                dirs.push(DVector::zeros(CONFIG_DIM));
                continue;
            };
            // Σ⁻¹ d = L⁻ᵀ (L⁻¹ d)
            let w = l.transpose().solve_upper_triangular(&z).unwrap_or_else(|| DVector::zeros(CONFIG_DIM));
            let log_det: f64 = (0..CONFIG_DIM).map(|i| l[(i, i)].abs().ln()).sum();
            terms.push(
                self.weights[k].ln()
                    - 0.5 * z.norm_squared()
                    - log_det
                    - 0.5 * CONFIG_DIM as f64 * (2.0 * std::f64::consts::PI).ln(),
            );
            dirs.push(-w);
        }
        let m = terms.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        if m == f64::NEG_INFINITY {
            return (m, [0.0; CONFIG_DIM]);
        }
        let total: f64 = terms.iter().map(|t| (t - m).exp()).sum();
        let mut g = [0.0; CONFIG_DIM];
        for (t, d) in terms.iter().zip(&dirs) {
            let r = (t - m).exp() / total;
            for i in 0..CONFIG_DIM {
                g[i] += r * d[i];
            }
        }
        (m + total.ln(), g)
    }

    /// The component means, heaviest first (the paper's "top" and "side"
    /// modes, Fig. 6), with their weights.
    pub fn modes(&self) -> Vec<(f64, [f64; CONFIG_DIM])> {
        let mut v: Vec<(f64, [f64; CONFIG_DIM])> =
            self.weights.iter().zip(&self.means).map(|(w, m)| (*w, std::array::from_fn(|i| m[i]))).collect();
        v.sort_by(|a, b| b.0.total_cmp(&a.0));
        v
    }
}

fn standard_normal<R: rand::Rng>(rng: &mut R) -> f64 {
    let (u1, u2): (f64, f64) = (rng.random::<f64>().max(f64::MIN_POSITIVE), rng.random());
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// Layout of the prior's output and the configuration normalisation.
#[derive(Clone, Debug, PartialEq)]
struct PriorMeta {
    components: usize,
    mean: Vec<f64>,
    std: Vec<f64>,
}

/// The three networks.
pub struct GraspModel {
    encoder: Plan,
    head: Plan,
    prior: Plan,
    meta: PriorMeta,
    features: usize,
    dir: PathBuf,
}

impl std::fmt::Debug for GraspModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GraspModel").field("dir", &self.dir).field("features", &self.features).finish()
    }
}

/// The most grasps the head scores in one tract run.
pub const HEAD_BATCH: usize = 4096;

fn model_err(file: &Path, reason: impl std::fmt::Display) -> Error {
    Error::Model { file: file.display().to_string(), reason: reason.to_string() }
}

/// Checks the networks against the CRC-32s in the meta's `onnx_crc32`
/// (`{"grasp_encoder.onnx": "cc28e442", ...}`, as training/train_grasp.py
/// writes them), where it has them. The prior's `mean` and `std` are of
/// the run that trained these networks: a network swapped in from another
/// run would load and give wrong grasps without a word, so it is refused.
/// A meta without the key (written before it) is taken as it is.
fn check_checksums(json: &serde_json::Value, meta_path: &Path, files: [(&Path, &[u8]); 3]) -> Result<()> {
    let Some(sums) = json.get("onnx_crc32") else { return Ok(()) };
    for (path, bytes) in files {
        let name = path.file_name().map(|n| n.to_string_lossy()).unwrap_or_default();
        let want = sums
            .get(name.as_ref())
            .and_then(|v| v.as_str())
            .filter(|h| h.len() == 8)
            .and_then(|h| u32::from_str_radix(h, 16).ok())
            .ok_or_else(|| model_err(meta_path, format!("'onnx_crc32' has no CRC-32 (8 hex digits) for {name}")))?;
        let got = crc32fast::hash(bytes);
        if got != want {
            return Err(model_err(
                path,
                format!(
                    "has CRC-32 {got:08x} where grasp_prior.json says {want:08x}: the networks and their \
                     grasp_prior.json are from different training runs (training/train_grasp.py writes all four \
                     together; finetune_head.py rewrites the head's)"
                ),
            ));
        }
    }
    Ok(())
}

fn load_plan(bytes: &[u8], path: &Path) -> Result<Plan> {
    let bad = |why: String| model_err(path, format!("not a usable ONNX model: {why}"));
    let proto =
        tract_onnx::onnx().proto_model_for_read(&mut std::io::Cursor::new(bytes)).map_err(|e| bad(format!("{e:#}")))?;
    // tract's reader panics on a graph output that no node produces: said
    // here as what it is, before the reader meets it.
    if let Some(name) = proto.graph.as_ref().and_then(unproduced_output) {
        return Err(bad(format!("its output {name:?} is made by no node, input or initializer")));
    }
    // A backstop for any other graph the reader panics on.
    let built = std::panic::catch_unwind(|| {
        tract_onnx::onnx()
            .model_for_proto_model(&proto)
            .and_then(|m| m.into_optimized())
            .and_then(|m| m.into_runnable())
    });
    match built {
        Ok(plan) => plan.map_err(|e| bad(format!("{e:#}"))),
        Err(_) => Err(bad("the ONNX reader failed on its graph".into())),
    }
}

/// The first graph output that is neither a node's output, a graph input
/// nor an initializer.
fn unproduced_output(g: &tract_onnx::pb::GraphProto) -> Option<&str> {
    let made: std::collections::HashSet<&str> = g
        .node
        .iter()
        .flat_map(|n| n.output.iter().map(String::as_str))
        .chain(g.input.iter().map(|v| v.name.as_str()))
        .chain(g.initializer.iter().map(|t| t.name.as_str()))
        .collect();
    g.output.iter().map(|v| v.name.as_str()).find(|n| !made.contains(n))
}

/// A run's first output (a graph with none is a bad file).
fn first(out: &[TValue], file: &Path) -> Result<Vec<f32>> {
    values(out.first().ok_or_else(|| model_err(file, "the model has no outputs"))?, file)
}

fn read(path: &Path) -> Result<Vec<u8>> {
    if !path.is_file() {
        return Err(model_err(path, "no such file (train the networks: see training/README.md)"));
    }
    std::fs::read(path).map_err(|e| model_err(path, e))
}

fn tensor(shape: &[usize], data: &[f32], file: &Path) -> Result<TValue> {
    Tensor::from_shape(shape, data).map(|t| t.into_tvalue()).map_err(|e| model_err(file, e))
}

fn values(t: &TValue, file: &Path) -> Result<Vec<f32>> {
    Ok(t.to_plain_array_view::<f32>().map_err(|e| model_err(file, e))?.iter().copied().collect())
}

impl GraspModel {
    /// The shipped networks of the repository's `models/`, built into the
    /// binary (so that an installed `jpp` or Python wheel needs no files).
    pub fn bundled() -> Result<Self> {
        Self::from_bytes(
            Path::new("models (bundled)"),
            include_str!("../../../../models/grasp_prior.json"),
            include_bytes!("../../../../models/grasp_encoder.onnx"),
            include_bytes!("../../../../models/grasp_head.onnx"),
            include_bytes!("../../../../models/grasp_prior.onnx"),
        )
    }

    /// Loads and checks the networks in `dir` (`grasp_prior.json`,
    /// `grasp_encoder.onnx`, `grasp_head.onnx`, `grasp_prior.onnx`).
    pub fn load(dir: &Path) -> Result<Self> {
        let meta_path = dir.join("grasp_prior.json");
        let text = std::fs::read_to_string(&meta_path).map_err(|e| model_err(&meta_path, e))?;
        let (ep, hp, pp) = (dir.join("grasp_encoder.onnx"), dir.join("grasp_head.onnx"), dir.join("grasp_prior.onnx"));
        Self::from_bytes(dir, &text, &read(&ep)?, &read(&hp)?, &read(&pp)?)
    }

    /// Loads and checks networks given as bytes; `dir` names them in errors.
    pub fn from_bytes(dir: &Path, meta_json: &str, encoder: &[u8], head: &[u8], prior: &[u8]) -> Result<Self> {
        let meta_path = dir.join("grasp_prior.json");
        let json: serde_json::Value = serde_json::from_str(meta_json).map_err(|e| model_err(&meta_path, e))?;
        let floats = |k: &str| -> Result<Vec<f64>> {
            json[k]
                .as_array()
                .filter(|a| a.len() == CONFIG_DIM)
                .and_then(|a| a.iter().map(|v| v.as_f64()).collect::<Option<Vec<f64>>>())
                .ok_or_else(|| model_err(&meta_path, format!("'{k}' must be {CONFIG_DIM} numbers")))
        };
        let components = json["components"]
            .as_u64()
            .filter(|&k| (1..=16).contains(&k))
            .ok_or_else(|| model_err(&meta_path, "'components' must be 1 to 16"))? as usize;
        // What the networks were trained for, where the file says it: the
        // configuration's length, and the voxel grid (cells a side, the
        // cube's side in metres). A file of other networks is refused here,
        // not read as if it were of these.
        if let Some(dim) = json.get("dim")
            && dim.as_u64() != Some(CONFIG_DIM as u64)
        {
            return Err(model_err(&meta_path, format!("'dim' is {dim}; jpp's grasp configuration has {CONFIG_DIM}")));
        }
        if let Some(grid) = json.get("grid") {
            let cells = grid["cells"].as_u64();
            let side = grid["side_m"].as_f64();
            if cells != Some(VOXELS as u64) || side.is_none_or(|s| (s - GRID_SIDE).abs() > 1e-9) {
                return Err(model_err(
                    &meta_path,
                    format!(
                        "'grid' is {grid}; jpp voxelises the object on {VOXELS} cells a side over {GRID_SIDE} m \
                         ({{\"cells\": {VOXELS}, \"side_m\": {GRID_SIDE}}})"
                    ),
                ));
            }
        }
        let meta = PriorMeta { components, mean: floats("mean")?, std: floats("std")? };
        if meta.std.iter().any(|s| !s.is_finite() || *s <= 0.0) {
            return Err(model_err(&meta_path, "'std' must be positive"));
        }
        let (ep, hp, pp) = (dir.join("grasp_encoder.onnx"), dir.join("grasp_head.onnx"), dir.join("grasp_prior.onnx"));
        let mut m = Self {
            encoder: load_plan(encoder, &ep)?,
            head: load_plan(head, &hp)?,
            prior: load_plan(prior, &pp)?,
            meta,
            features: 0,
            dir: dir.to_path_buf(),
        };
        // Check the shapes once, with an empty grid.
        let out = m.encoder.run(tvec![tensor(&[1, 1, VOXELS, VOXELS, VOXELS], &vec![0.0; VOXELS.pow(3)], &ep)?]);
        let f =
            first(&out.map_err(|e| model_err(&ep, format!("does not take [1, 1, 32, 32, 32] voxels: {e:#}")))?, &ep)?;
        m.features = f.len();
        let enc = Encoding { features: f, extent: [0.1; 3] };
        // The head runs on batches (every reached grasp at once): a head
        // exported with a fixed batch of 1 is refused here, not at a plan.
        let config = [0.0, 0.0, 0.2, 0.0, 0.0, -1.0, 1.0, 0.0, 0.0, 0.0];
        m.head(&enc, &[config])?;
        m.head(&enc, &[config; 2]).map_err(|e| match e {
            Error::Model { reason, .. } => model_err(&hp, format!("does not take a batch of 2 grasps: {reason}")),
            e => e,
        })?;
        m.prior_raw(&enc)?;
        // Last, so that a corrupt or misshapen file is named for what is
        // wrong with it, and a sound network of another run for that.
        check_checksums(&json, &meta_path, [(&ep, encoder), (&hp, head), (&pp, prior)])?;
        Ok(m)
    }

    /// Length of the encoder's feature vector.
    pub fn feature_len(&self) -> usize {
        self.features
    }

    /// Encodes an object's voxel grid (one batch-1 encoder run).
    pub fn encode(&self, grid: &VoxelGrid) -> Result<Encoding> {
        let e = &self.dir.join("grasp_encoder.onnx");
        let out = self
            .encoder
            .run(tvec![tensor(&[1, 1, VOXELS, VOXELS, VOXELS], &grid.occupancy, e)?])
            .map_err(|x| model_err(e, x))?;
        let x = grid.frame.extent;
        Ok(Encoding { features: first(&out, e)?, extent: [x.x as f32, x.y as f32, x.z as f32] })
    }

    /// The head on a batch of configurations: logits and their gradients,
    /// one tract run per [`HEAD_BATCH`] of them.
    pub fn head(&self, enc: &Encoding, configs: &[[f64; CONFIG_DIM]]) -> Result<Vec<HeadOutput>> {
        // In runs of at most HEAD_BATCH: a million grasps in one would
        // need gigabytes of activations.
        let mut out = Vec::with_capacity(configs.len());
        for chunk in configs.chunks(HEAD_BATCH) {
            out.extend(self.head_batch(enc, chunk)?);
        }
        Ok(out)
    }

    fn head_batch(&self, enc: &Encoding, configs: &[[f64; CONFIG_DIM]]) -> Result<Vec<HeadOutput>> {
        let h = &self.dir.join("grasp_head.onnx");
        let b = configs.len();
        if b == 0 {
            return Ok(vec![]);
        }
        if enc.features.len() != self.features {
            return Err(Error::SizeMismatch {
                what: "encoding".into(),
                expected: self.features,
                got: enc.features.len(),
            });
        }
        let feats: Vec<f32> = (0..b).flat_map(|_| enc.features.iter().copied()).collect();
        let g: Vec<f32> = configs.iter().flat_map(|c| c.iter().map(|&v| v as f32)).collect();
        let out = self
            .head
            .run(tvec![tensor(&[b, self.features], &feats, h)?, tensor(&[b, CONFIG_DIM], &g, h)?])
            .map_err(|e| model_err(h, format!("head run failed: {e:#}")))?;
        if out.len() != 2 {
            return Err(model_err(h, format!("head has {} outputs, expected logit and grad", out.len())));
        }
        let (l, d) = (values(&out[0], h)?, values(&out[1], h)?);
        if l.len() != b || d.len() != b * CONFIG_DIM {
            return Err(model_err(
                h,
                format!("head outputs have {} and {} values for a batch of {b}", l.len(), d.len()),
            ));
        }
        Ok((0..b)
            .map(|i| HeadOutput { logit: l[i] as f64, grad: std::array::from_fn(|k| d[i * CONFIG_DIM + k] as f64) })
            .collect())
    }

    /// The prior network's raw output for one object (see
    /// `training/train_grasp.py` for the packing).
    pub fn prior_raw(&self, enc: &Encoding) -> Result<Vec<f32>> {
        let p = &self.dir.join("grasp_prior.onnx");
        // Checked here, not left to the network: its ReLUs turn NaN into 0,
        // so features that are not numbers would give a finite mixture that
        // means nothing.
        if enc.features.iter().chain(&enc.extent).any(|v| !v.is_finite()) {
            return Err(model_err(p, "the object's encoding is not finite (NaN or infinite features or extent)"));
        }
        let out = self
            .prior
            .run(tvec![tensor(&[1, self.features], &enc.features, p)?, tensor(&[1, 3], &enc.extent, p)?])
            .map_err(|e| model_err(p, format!("prior run failed: {e:#}")))?;
        let raw = first(&out, p)?;
        let per = 1 + CONFIG_DIM + CONFIG_DIM * (CONFIG_DIM + 1) / 2;
        if raw.len() != self.meta.components * per {
            return Err(model_err(
                p,
                format!("prior gives {} values, grasp_prior.json says {} × {per}", raw.len(), self.meta.components),
            ));
        }
        Ok(raw)
    }

    /// The prior mixture for one object, in configuration space.
    pub fn prior(&self, enc: &Encoding) -> Result<Mixture> {
        let raw = self.prior_raw(enc)?;
        let per = 1 + CONFIG_DIM + CONFIG_DIM * (CONFIG_DIM + 1) / 2;
        let (mean, std) = (&self.meta.mean, &self.meta.std);
        let logits: Vec<f64> = (0..self.meta.components).map(|k| raw[k * per] as f64).collect();
        let m = logits.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let z: f64 = logits.iter().map(|l| (l - m).exp()).sum();
        let weights = logits.iter().map(|l| (l - m).exp() / z).collect();
        let mut means = Vec::new();
        let mut chol = Vec::new();
        for k in 0..self.meta.components {
            let c = &raw[k * per..(k + 1) * per];
            means.push(DVector::from_iterator(CONFIG_DIM, (0..CONFIG_DIM).map(|i| mean[i] + std[i] * c[1 + i] as f64)));
            // Row-major lower triangle; diagonal stored as its log (clamped as in training).
            let mut l = DMatrix::zeros(CONFIG_DIM, CONFIG_DIM);
            let mut t = 1 + CONFIG_DIM;
            for i in 0..CONFIG_DIM {
                for j in 0..=i {
                    let v = c[t] as f64;
                    l[(i, j)] = if i == j { v.clamp(-7.0, 5.0).exp() } else { v };
                    t += 1;
                }
            }
            // Configuration = mean + std ∘ z, so L_config = diag(std) · L_z.
            for i in 0..CONFIG_DIM {
                for j in 0..CONFIG_DIM {
                    l[(i, j)] *= std[i];
                }
            }
            chol.push(l);
        }
        // (A network that gives a non-finite value for this object gives
        // no mixture: an error naming the file, not NaN samples.)
        Mixture::new(weights, means, chol).map_err(|e| {
            model_err(&self.dir.join("grasp_prior.onnx"), format!("gives no usable mixture for this object: {e}"))
        })
    }
}
