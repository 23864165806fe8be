//! `jpp fk` and `jpp ik`: forward and inverse kinematics of a URDF chain,
//! JSON on stdout. The URDF defaults to the bundled iiwa 7 + hand (built in).

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use clap::Args;
use jpp_core::robot::{Chain, IkOptions, IkStatus, IkTarget, RobotModel, solve_ik};
use nalgebra::{Point3, Quaternion, UnitQuaternion};

/// What selects a chain.
#[derive(Debug, Clone, Args)]
pub struct ChainArgs {
    /// URDF file (default: the bundled iiwa7_reflex).
    #[arg(long)]
    pub urdf: Option<PathBuf>,
    /// Directories searched for package:// URIs.
    #[arg(long = "package-dir")]
    pub package_dirs: Vec<PathBuf>,
    /// Base link of the chain.
    #[arg(long, default_value = "iiwa_link_0")]
    pub base: String,
    /// Tip link of the chain.
    #[arg(long, default_value = "iiwa_link_ee")]
    pub tip: String,
}

impl ChainArgs {
    fn chain(&self) -> Result<Chain> {
        let model = match &self.urdf {
            Some(path) => RobotModel::from_urdf_file(path, &self.package_dirs)?,
            None if !self.package_dirs.is_empty() => {
                anyhow::bail!("--package-dir is for the meshes of a --urdf; the bundled robot needs none")
            }
            None => RobotModel::bundled()?,
        };
        Ok(Chain::new(&model, &self.base, &self.tip)?)
    }
}

/// Arguments of `jpp fk`.
#[derive(Debug, Clone, Args)]
pub struct FkArgs {
    #[command(flatten)]
    chain: ChainArgs,
    /// Joint values Q1,Q2,... (radians or metres), the chain's movable joints from base to tip.
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    q: Vec<f64>,
}

/// Arguments of `jpp ik`.
#[derive(Debug, Clone, Args)]
pub struct IkArgs {
    #[command(flatten)]
    chain: ChainArgs,
    /// Target position X,Y,Z of the tip in the base frame (metres).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    position: Vec<f64>,
    /// Target orientation as a quaternion X,Y,Z,W; position-only IK without it.
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    quaternion: Option<Vec<f64>>,
    /// Initial joint values (default: mid-range).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    seed: Option<Vec<f64>>,
    /// Random restarts after the seed.
    #[arg(long, default_value_t = 30)]
    restarts: usize,
}

fn finite(what: &str, v: &[f64], n: usize) -> Result<()> {
    if v.len() != n {
        bail!("{what} needs {n} values, got {}", v.len());
    }
    if v.iter().any(|x| !x.is_finite()) {
        bail!("{what} has a non-finite value");
    }
    Ok(())
}

/// Runs `jpp fk`; returns the JSON line.
pub fn fk(args: &FkArgs) -> Result<String> {
    let chain = args.chain.chain()?;
    finite("--q", &args.q, chain.dof())
        .with_context(|| format!("chain joints are {}", chain.joint_names().join(",")))?;
    let x = chain.tip_pose(&args.q)?;
    let q = x.rotation.into_inner();
    Ok(serde_json::json!({
        "position": [x.translation.x, x.translation.y, x.translation.z],
        "quaternion": [q.i, q.j, q.k, q.w],
        "joints": chain.joint_names(),
    })
    .to_string())
}

/// Runs `jpp ik`; returns the JSON line (also when not converged).
pub fn ik(args: &IkArgs) -> Result<String> {
    let chain = args.chain.chain()?;
    finite("--position", &args.position, 3)?;
    let p = Point3::new(args.position[0], args.position[1], args.position[2]);
    let target = match &args.quaternion {
        Some(v) => {
            finite("--quaternion", v, 4)?;
            let q = Quaternion::new(v[3], v[0], v[1], v[2]);
            if q.norm() < 1e-9 {
                bail!("--quaternion must not be zero");
            }
            IkTarget::pose(&nalgebra::Isometry3::from_parts(p.coords.into(), UnitQuaternion::from_quaternion(q)))
        }
        None => IkTarget::position(p),
    };
    let seed: Vec<f64> = match &args.seed {
        Some(s) => {
            finite("--seed", s, chain.dof())?;
            s.clone()
        }
        None => chain
            .lower()
            .iter()
            .zip(chain.upper())
            .map(|(l, u)| if l.is_finite() && u.is_finite() { 0.5 * (l + u) } else { 0.0 })
            .collect(),
    };
    let r = solve_ik(&chain, &target, &seed, &IkOptions { restarts: args.restarts, ..IkOptions::default() })?;
    let status = match r.status {
        IkStatus::Converged => "converged",
        IkStatus::NotConverged => "not_converged",
    };
    Ok(serde_json::json!({
        "status": status,
        "q": r.q,
        "position_error": r.position_error,
        "orientation_error": r.orientation_error,
        "joints": chain.joint_names(),
    })
    .to_string())
}
