//! `jpp serve`'s configuration: a TOML file (every key optional, see
//! `config/jpp.toml` for the commented defaults), overridden by flags.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use serde::{Deserialize, Serialize};

/// Everything `jpp serve` can be told.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct Config {
    /// Key-expression namespace: the daemon answers on `jpp/<namespace>/…`.
    pub namespace: String,
    /// Planning threads (each plan also uses rayon's pool for its starts).
    pub workers: usize,
    /// Requests waiting for a worker; beyond it a request is answered busy.
    pub queue: usize,
    /// Deadline of a request that sets none, seconds.
    pub default_deadline_s: f64,
    /// Planner of a request that names none: joint, sequential or sampling.
    pub default_planner: String,
    /// Persistent scenes are evicted, least recently used first, above this.
    pub scene_memory_mb: f64,
    /// The largest request, scene update or streamed cloud taken (MiB of
    /// its encoding): a larger one is answered INVALID_ARGUMENT (a stream's
    /// is dropped) before it is copied, decoded or logged.
    pub max_request_mb: f64,
    /// Zenoh transport.
    pub zenoh: ZenohConfig,
    /// MCAP logging.
    pub log: LogConfig,
}

/// The Zenoh session.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct ZenohConfig {
    /// `peer` (no router needed on one machine) or `client`.
    pub mode: String,
    /// Endpoints to listen on. The default is loopback only.
    pub listen: Vec<String>,
    /// Endpoints to connect to (a router, other daemons).
    pub connect: Vec<String>,
    /// UDP multicast scouting. Off by default: it sends packets off the
    /// machine.
    pub multicast_scouting: bool,
    /// A full Zenoh configuration file (json5) used instead of the keys
    /// above, for routers, TLS or access control: `mode`, `listen`,
    /// `connect` and `multicast_scouting` (and the flags that set them) are
    /// then not used, and `jpp serve` names the file, not them, as its
    /// endpoints.
    pub config_file: Option<PathBuf>,
}

/// MCAP logs.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct LogConfig {
    /// Folder for the logs; empty: no logging.
    pub dir: PathBuf,
    /// A new file is started when one reaches this size.
    pub max_file_mb: f64,
    /// Target size of a compressed chunk.
    pub chunk_kb: u64,
    /// `zstd` or `none`.
    pub compression: String,
}

impl Default for Config {
    fn default() -> Self {
        Self {
            namespace: "default".into(),
            workers: 1,
            queue: 4,
            default_deadline_s: 30.0,
            default_planner: "joint".into(),
            scene_memory_mb: 1024.0,
            max_request_mb: 256.0,
            zenoh: ZenohConfig::default(),
            log: LogConfig::default(),
        }
    }
}

impl Default for ZenohConfig {
    fn default() -> Self {
        Self {
            mode: "peer".into(),
            listen: vec!["tcp/127.0.0.1:7447".into()],
            connect: vec![],
            multicast_scouting: false,
            config_file: None,
        }
    }
}

impl Default for LogConfig {
    fn default() -> Self {
        Self { dir: PathBuf::from("logs"), max_file_mb: 256.0, chunk_kb: 512, compression: "zstd".into() }
    }
}

/// The commented default configuration (`jpp serve --print-config`).
pub const DEFAULT_TOML: &str = include_str!("../../../../config/jpp.toml");

impl Config {
    /// Reads a TOML file; unknown keys are errors.
    pub fn from_file(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        let c: Config = toml::from_str(&text).with_context(|| format!("{}", path.display()))?;
        c.validate().with_context(|| format!("{}", path.display()))?;
        Ok(c)
    }

    /// The configuration as TOML (what `jpp serve` writes into its logs).
    pub fn to_toml(&self) -> Result<String> {
        Ok(toml::to_string(self)?)
    }

    /// A configuration from TOML text (checked).
    pub fn from_toml(text: &str) -> Result<Self> {
        let c: Config = toml::from_str(text)?;
        c.validate()?;
        Ok(c)
    }

    /// The service's options of this configuration: the daemon's, and
    /// `jpp replay`'s, so that a replay plans as the daemon did.
    pub fn service_options(&self) -> Result<super::service::ServiceOptions> {
        self.validate()?;
        Ok(super::service::ServiceOptions {
            default_deadline: std::time::Duration::from_secs_f64(self.default_deadline_s),
            default_planner: self.default_planner.parse().map_err(anyhow::Error::msg)?,
            scene_memory_limit: (self.scene_memory_mb * 1024.0 * 1024.0) as u64,
            ..super::service::ServiceOptions::default()
        })
    }

    /// Checks ranges and names.
    pub fn validate(&self) -> Result<()> {
        if self.namespace.is_empty() || self.namespace.contains(['/', '*', '$', '#', '?', '@']) {
            bail!("namespace '{}' must be one non-empty key chunk (no / * $ # ? @)", self.namespace);
        }
        if self.workers == 0 {
            bail!("workers must be ≥ 1");
        }
        if !(self.default_deadline_s.is_finite()
            && self.default_deadline_s > 0.0
            && std::time::Duration::try_from_secs_f64(self.default_deadline_s).is_ok())
        {
            bail!("default_deadline_s must be > 0 and finite (at most about 1.8e19), got {}", self.default_deadline_s);
        }
        if !(self.scene_memory_mb.is_finite() && self.scene_memory_mb > 0.0) {
            bail!("scene_memory_mb must be > 0, got {}", self.scene_memory_mb);
        }
        if !(self.max_request_mb.is_finite() && self.max_request_mb > 0.0) {
            bail!("max_request_mb must be > 0 and finite, got {}", self.max_request_mb);
        }
        self.default_planner.parse::<jpp_core::planner::PlannerKind>().map_err(anyhow::Error::msg)?;
        if !["peer", "client"].contains(&self.zenoh.mode.as_str()) {
            bail!("zenoh.mode must be 'peer' or 'client', got '{}'", self.zenoh.mode);
        }
        if !["zstd", "none"].contains(&self.log.compression.as_str()) {
            bail!("log.compression must be 'zstd' or 'none', got '{}'", self.log.compression);
        }
        if !(self.log.max_file_mb.is_finite() && self.log.max_file_mb > 0.0) || self.log.chunk_kb == 0 {
            bail!("log.max_file_mb and log.chunk_kb must be > 0");
        }
        Ok(())
    }

    /// The Zenoh session's configuration.
    pub fn zenoh_config(&self) -> Result<zenoh::Config> {
        zenoh_config(&self.zenoh)
    }
}

/// A Zenoh configuration from jpp's keys (or the file they name).
pub fn zenoh_config(z: &ZenohConfig) -> Result<zenoh::Config> {
    if let Some(file) = &z.config_file {
        return zenoh::Config::from_file(file).map_err(|e| anyhow::anyhow!("zenoh config {}: {e}", file.display()));
    }
    let mut c = zenoh::Config::default();
    let json = |v: &Vec<String>| serde_json::to_string(v).unwrap_or_else(|_| "[]".into());
    let set = |c: &mut zenoh::Config, key: &str, value: String| {
        c.insert_json5(key, &value).map_err(|e| anyhow::anyhow!("zenoh config {key} = {value}: {e}"))
    };
    set(&mut c, "mode", format!("\"{}\"", z.mode))?;
    set(&mut c, "listen/endpoints", json(&z.listen))?;
    set(&mut c, "connect/endpoints", json(&z.connect))?;
    set(&mut c, "scouting/multicast/enabled", z.multicast_scouting.to_string())?;
    Ok(c)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shipped_file_is_the_defaults() {
        let c: Config = toml::from_str(DEFAULT_TOML).unwrap();
        c.validate().unwrap();
        let d = Config::default();
        assert_eq!(format!("{c:?}"), format!("{d:?}"));
    }

    #[test]
    fn bad_values_are_named() {
        let e = toml::from_str::<Config>("wrkers = 2").unwrap_err().to_string();
        assert!(e.contains("wrkers"), "{e}");
        let c = Config { namespace: "a/b".into(), ..Config::default() };
        assert!(c.validate().unwrap_err().to_string().contains("namespace"));
        let c = Config { default_planner: "greedy".into(), ..Config::default() };
        assert!(c.validate().unwrap_err().to_string().contains("greedy"));
        // Too large for a duration: refused here, not a panic at start.
        let c = Config { default_deadline_s: 1e20, ..Config::default() };
        assert!(c.validate().unwrap_err().to_string().contains("default_deadline_s"));
    }

    #[test]
    fn the_service_options_carry_the_scene_memory_limit() {
        // The daemon's and `jpp replay`'s (replay used the 1 GiB default).
        let c = Config { scene_memory_mb: 2.0, default_deadline_s: 7.5, ..Config::default() };
        let o = c.service_options().unwrap();
        assert_eq!((o.scene_memory_limit, o.default_deadline.as_secs_f64()), (2 << 20, 7.5));
    }
}
