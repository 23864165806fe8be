//! The planning daemon: `jpp serve` and `jpp replay`.
//!
//! - [`service`]: requests without transport (persistent scenes, planning).
//! - [`server`]: Zenoh queryables, the worker pool, shutdown.
//! - [`client`]: a Rust client of the daemons of a namespace.
//! - [`log`]: MCAP logs with Foxglove schemas.
//! - [`replay`](mod@replay): re-running a log.
//! - [`config`]: the TOML configuration.

pub mod client;
pub mod config;
mod gate;
pub mod log;
pub mod replay;
pub mod server;
pub mod service;

use std::path::PathBuf;
use std::sync::Arc;

use anyhow::{Context, Result};
use clap::Args;

use config::Config;

/// `jpp serve`.
#[derive(Debug, Args)]
pub struct ServeArgs {
    /// A TOML configuration (see `--print-config` for every key).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Print the commented default configuration and exit.
    #[arg(long)]
    pub print_config: bool,
    /// Key-expression namespace (`jpp/<namespace>/…`).
    #[arg(long)]
    pub namespace: Option<String>,
    /// Endpoint to listen on (repeatable; replaces the configured ones).
    #[arg(long)]
    pub listen: Vec<String>,
    /// Endpoint to connect to (repeatable; replaces the configured ones).
    #[arg(long)]
    pub connect: Vec<String>,
    /// Planning threads.
    #[arg(long)]
    pub workers: Option<usize>,
    /// Queued requests before answering busy.
    #[arg(long)]
    pub queue: Option<usize>,
    /// Folder for MCAP logs ("" for none).
    // clap's PathBuf parser refuses an empty value; "" is how logging is turned off.
    #[arg(long, value_parser = clap::builder::TypedValueParser::map(clap::builder::OsStringValueParser::new(), PathBuf::from))]
    pub log_dir: Option<PathBuf>,
}

impl ServeArgs {
    /// The configuration: file (or defaults), then flags.
    pub fn config(&self) -> Result<Config> {
        let mut c = match &self.config {
            Some(p) => Config::from_file(p)?,
            None => Config::default(),
        };
        if let Some(n) = &self.namespace {
            c.namespace = n.clone();
        }
        if !self.listen.is_empty() {
            c.zenoh.listen = self.listen.clone();
        }
        if !self.connect.is_empty() {
            c.zenoh.connect = self.connect.clone();
        }
        if let Some(w) = self.workers {
            c.workers = w;
        }
        if let Some(q) = self.queue {
            c.queue = q;
        }
        if let Some(d) = &self.log_dir {
            c.log.dir = d.clone();
        }
        c.validate()?;
        Ok(c)
    }
}

/// `jpp serve`.
pub fn serve(args: &ServeArgs) -> Result<String> {
    if args.print_config {
        return Ok(config::DEFAULT_TOML.trim_end().to_string());
    }
    server::serve(&args.config()?)
}

/// `jpp replay`.
#[derive(Debug, Args)]
pub struct ReplayArgs {
    /// The MCAP files of one log, in order (a folder: all its .mcap files).
    #[arg(required = true)]
    pub logs: Vec<PathBuf>,
    /// The daemon's configuration when it wrote the log (its defaults apply
    /// to requests that set none); default: the one the daemon wrote into
    /// the log's first file.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Largest joint difference (rad) still counted as the same plan.
    #[arg(long, default_value_t = 1e-6)]
    pub tolerance: f64,
}

/// `jpp replay`: fails when a plan differs.
pub fn replay(args: &ReplayArgs) -> Result<String> {
    let mut files = vec![];
    for p in &args.logs {
        if p.is_dir() {
            files.extend(log::log_files(p)?);
        } else {
            files.push(p.clone());
        }
    }
    // One daemon run: each numbers its messages from 1, so two runs' would mix.
    let mut runs = std::collections::BTreeMap::<String, usize>::new();
    for f in &files {
        if let Some(id) = log::daemon_metadata(f)?.and_then(|m| m.get("daemon_id").cloned()) {
            *runs.entry(id).or_default() += 1;
        }
    }
    if runs.len() > 1 {
        let list: Vec<String> = runs.iter().map(|(id, n)| format!("{id} ({n} files)")).collect();
        anyhow::bail!(
            "the logs are of {} daemon runs: {}; replay one run's files (jpp-<daemon id>-*.mcap)",
            runs.len(),
            list.join(", ")
        );
    }
    // The configuration: as given, else as the daemon logged it, else the defaults.
    let logged = match files.first() {
        Some(f) => log::daemon_metadata(f)?.and_then(|m| m.get("config_toml").cloned()),
        None => None,
    };
    let (cfg, source) = match (&args.config, logged) {
        (Some(p), _) => (Config::from_file(p)?, p.display().to_string()),
        (None, Some(text)) => (Config::from_toml(&text).context("the configuration in the log")?, "the log's".into()),
        (None, None) => (Config::default(), "the default".into()),
    };
    let opts = cfg.service_options()?;
    let planner = Arc::new(jpp_core::planner::Planner::bundled().context("loading the bundled planner")?);
    let r = replay::replay(&files, planner, opts, args.tolerance)?;
    let mut text = format!(
        "replayed {} scene updates and {} plans from {} file(s) with {source} configuration: {} match, {} differ, {} not replayed (refused or unanswered)",
        r.updates,
        r.plans.len(),
        files.len(),
        r.plans.len() - r.mismatches(),
        r.mismatches(),
        r.skipped
    );
    for (f, why) in &r.cut_short {
        text.push_str(&format!("\n  {} ends early (read to its last whole record: {why})", f.display()));
    }
    for c in r.plans.iter().filter(|c| !c.matches) {
        text.push_str(&format!("\n  #{} '{}': {}", c.sequence, c.request_id, c.difference));
    }
    if r.mismatches() > 0 {
        anyhow::bail!("{text}");
    }
    Ok(text)
}

#[cfg(test)]
mod tests {
    use std::collections::BTreeMap;

    use clap::Parser;

    use crate::cli::{Cli, Command};

    fn serve_config(args: &[&str]) -> super::config::Config {
        let cli = Cli::try_parse_from([&["jpp", "serve"], args].concat()).unwrap();
        let Command::Serve(a) = cli.command else { panic!("not serve") };
        a.config().unwrap()
    }

    #[test]
    fn flags_override_the_config_and_an_empty_log_dir_turns_logging_off() {
        let c = serve_config(&["--log-dir", "", "--namespace", "lab", "--workers", "3"]);
        assert!(c.log.dir.as_os_str().is_empty());
        assert_eq!((c.namespace.as_str(), c.workers), ("lab", 3));
        assert_eq!(serve_config(&["--log-dir", "x"]).log.dir, std::path::PathBuf::from("x"));
        assert_eq!(serve_config(&[]).log.dir, std::path::PathBuf::from("logs"));
    }

    #[test]
    fn replay_refuses_the_logs_of_two_daemon_runs() {
        // Each run numbers its messages from 1: mixed, one run's requests
        // would meet the other's responses.
        let dir = tempfile::tempdir().unwrap();
        let cfg = super::config::LogConfig { dir: dir.path().to_path_buf(), ..Default::default() };
        for id in ["run1", "run2"] {
            let meta = BTreeMap::from([("daemon_id".to_string(), id.to_string())]);
            super::log::McapLog::open(&cfg, id, meta).unwrap().unwrap().close().unwrap();
        }
        let args = super::ReplayArgs { logs: vec![dir.path().to_path_buf()], config: None, tolerance: 1e-6 };
        let e = super::replay(&args).unwrap_err().to_string();
        assert!(e.contains("2 daemon runs") && e.contains("run1") && e.contains("run2"), "{e}");
    }
}
