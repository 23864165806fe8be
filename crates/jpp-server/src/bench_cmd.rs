//! `jpp bench`: the paper's experiments in jpp-sim's physics — every trial
//! of a suite planned by each planner, executed and judged — written as a
//! JSON of every trial, per-suite likelihood plots (PNG) and a Markdown
//! report (see [`jpp_sim::bench`] for the suites).

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::Args;
use jpp_core::planner::PlannerKind;
use jpp_sim::bench::{Bench, Contender, Suite, TrialRecord};
use jpp_sim::report::{
    by_object, by_object_markdown, calibration, calibration_markdown, likelihood_png, markdown, paired, repeated_seed,
    summarise,
};

use crate::staged::Staged;

/// Where `jpp bench` writes by default.
const DEFAULT_OUT: &str = "out/bench";

/// Arguments of `jpp bench`.
#[derive(Debug, Clone, Args)]
pub struct BenchArgs {
    /// `unreachable-target`, `clutter-pack`, `inline`, `stack` or `all`.
    #[arg(long, default_value = "all")]
    pub suite: String,
    /// Trials per suite (default: the suite's own: 30, 16, 3, 3).
    #[arg(long)]
    pub trials: Option<usize>,
    /// Seed of the scenes and cameras.
    #[arg(long, default_value_t = 2026)]
    pub seed: u64,
    /// Seeds of the planners' own random choices, comma-separated: every
    /// trial is planned once per seed, and the report gives the place
    /// successes per seed beside their sum (the spread is the noise a
    /// change must beat).
    #[arg(long, value_delimiter = ',', default_value = "0")]
    pub planner_seeds: Vec<u64>,
    /// Directory for `trials.json` and the plots.
    #[arg(long, default_value = DEFAULT_OUT)]
    pub out: PathBuf,
    /// Where to write the Markdown report (default: `OUT/results.md`).
    #[arg(long)]
    pub report: Option<PathBuf>,
}

fn write(path: &Path, bytes: &[u8]) -> Result<()> {
    std::fs::write(path, bytes).with_context(|| format!("cannot write {}", path.display()))
}

fn save_trials(path: &Path, records: &[TrialRecord]) -> Result<()> {
    write(path, serde_json::to_string_pretty(records)?.as_bytes())
}

/// The error of a trial that failed mid-run (`what`), once the records of
/// the trials finished before it are written to `path`
/// (`trials.partial.json`, so that a full run's `trials.json` beside it is
/// not replaced by a part of one): a long run's work is kept.
fn keep_finished(path: &Path, records: &[TrialRecord], what: &str, err: anyhow::Error) -> anyhow::Error {
    let kept = match save_trials(path, records) {
        Ok(()) => format!("the {} trials finished before it are in {}", records.len(), path.display()),
        Err(e) => format!("the trials finished before it could not be saved either ({e:#})"),
    };
    err.context(format!("{what} failed; {kept}"))
}

/// Runs `jpp bench`; returns a one-line summary per suite and planner.
pub fn run(args: &BenchArgs) -> Result<String> {
    let suites = if args.suite == "all" { Suite::ALL.to_vec() } else { vec![Suite::parse(&args.suite)?] };
    if args.trials == Some(0) {
        bail!("--trials must be at least 1");
    }
    if args.planner_seeds.is_empty() {
        bail!("--planner-seeds needs at least one seed");
    }
    if let Some(s) = repeated_seed(&args.planner_seeds) {
        bail!("--planner-seeds lists {s} twice: a planner's runs of one trial would be two records of it");
    }
    // Both places are made ready before the trials run (a full run takes
    // a quarter of an hour), so that a bad path fails at once.
    std::fs::create_dir_all(&args.out).with_context(|| format!("cannot create {}", args.out.display()))?;
    let trials_path = args.out.join("trials.json");
    let partial_path = args.out.join("trials.partial.json");
    let report_path = args.report.clone().unwrap_or_else(|| args.out.join("results.md"));
    if report_path.is_dir() {
        bail!("--report {} is a directory; give the report's file name", report_path.display());
    }
    let report_dir = report_path.parent().map(Path::to_path_buf).unwrap_or_default();
    if !report_dir.as_os_str().is_empty() {
        std::fs::create_dir_all(&report_dir).with_context(|| format!("cannot create {}", report_dir.display()))?;
    }
    let mut bench = Bench::bundled()?;
    let start = Instant::now();
    let mut records: Vec<TrialRecord> = Vec::new();
    for &planner_seed in &args.planner_seeds {
        bench.options.seed = planner_seed;
        for &suite in &suites {
            for k in 0..args.trials.unwrap_or(suite.default_trials()) {
                for &who in suite.planners() {
                    match bench.run_trial(suite, k, args.seed, who) {
                        Ok(record) => records.push(record),
                        Err(e) => {
                            let what = format!(
                                "{} trial {k}, {} planner, planner seed {planner_seed}",
                                suite.name(),
                                who.name()
                            );
                            return Err(keep_finished(&partial_path, &records, &what, e.into()));
                        }
                    }
                }
            }
        }
    }
    // Every output to a temporary beside it, renamed into place together
    // at the end: a failure on the way leaves the last run's files whole.
    let mut staged = Staged::default();
    save_trials(&staged.path(&trials_path)?, &records)?;
    let mut plots = Vec::new();
    for &suite in &suites {
        let rs: Vec<TrialRecord> = records.iter().filter(|r| r.suite == suite.name()).cloned().collect();
        let file = args.out.join(format!("likelihood_{}.png", suite.name()));
        write(&staged.path(&file)?, &likelihood_png(&rs)?)?;
        let rel = pathdiff(&file, &report_dir);
        plots.push((suite.name().to_string(), rel));
    }
    let summaries = summarise(&records)?;
    let matched = Contender::SequentialMatched.options(&bench.options);
    let header = format!(
        "# Results: the paper's experiments in jpp-sim\n\n\
         Written by `jpp bench --suite {} --seed {}{}{}{}` in {:.0} s on {} threads. Objects from the held-out \
         split; every plan from the clouds jpp-sim's cameras see; every plan executed in rapier and judged by \
         jpp-sim's thresholds (crates/jpp-sim/README.md). A step succeeds when the grasp holds, the object \
         comes to rest within 5 cm and 15° of the planned pose, with no clutter tipped 15° or moved more than \
         3 cm, and the arm neither collides (the palm no more than 5 mm into a table) nor leaves its reach; a \
         step with no plan counts as failed for the grasp and the place, and so does every step of a sequence \
         (inline, stack) after a failed one, not attempted. A run is one trial (a scene) planned under one \
         planner seed. `sequential-matched` is the sequential planner given the joint planner's compute \
         ({} grasp starts where its default is {}: {} local solves against the joint planner's {}), run on the two \
         suites with targets. Plan times start with the clouds (the SDFs are built in them) and are over the steps \
         attempted; medians of an even count are the mean of the middle two. The paper's numbers are from a real robot. What fails most and why, and what \
         to do about it: [results_analysis.md](results_analysis.md) (written by hand; this file is \
         regenerated).\n",
        args.suite,
        args.seed,
        args.trials.map(|t| format!(" --trials {t}")).unwrap_or_default(),
        if args.planner_seeds == [0] {
            String::new()
        } else {
            format!(" --planner-seeds {}", args.planner_seeds.iter().map(u64::to_string).collect::<Vec<_>>().join(","))
        },
        // Where it wrote, so that the line run again writes the same files.
        [
            (args.out != Path::new(DEFAULT_OUT)).then(|| format!(" --out {}", args.out.display())),
            args.report.as_ref().map(|r| format!(" --report {}", r.display())),
        ]
        .into_iter()
        .flatten()
        .collect::<String>(),
        start.elapsed().as_secs_f64(),
        rayon::current_num_threads(),
        matched.grasp_starts,
        bench.options.grasp_starts,
        matched.max_local_solves(PlannerKind::Sequential),
        bench.options.max_local_solves(PlannerKind::Joint),
    );
    let pairs = paired(&records, PlannerKind::Joint.name()).context("pairing the planners' trials for the report")?;
    let mut report = markdown(&summaries, &pairs, &header, &plots);
    report += &by_object_markdown(&by_object(&records));
    report += &calibration_markdown(&calibration(&records));
    write(&staged.path(&report_path)?, report.as_bytes())?;
    staged.commit()?;
    // A partial set from an earlier failed run is stale now.
    let _ = std::fs::remove_file(&partial_path);
    Ok(summaries
        .iter()
        .map(|s| {
            format!(
                "{} {}: place {}/{} grasp {}/{} likelihood {:.2} plan {:.2} s",
                s.suite, s.planner, s.places, s.steps, s.grasps, s.steps, s.mean_likelihood, s.plan_seconds[0]
            )
        })
        .collect::<Vec<_>>()
        .join("\n"))
}

/// `path` relative to the directory `dir` (with `..` where needed), for a
/// link in a report written in `dir`. Both folders are resolved through
/// the file system where they exist (a `..` or a link in either named as
/// what it is, not compared as a folder's name); `path`'s file need not
/// exist yet.
fn pathdiff(path: &Path, dir: &Path) -> String {
    let abs = |p: &Path| {
        let p = if p.as_os_str().is_empty() { Path::new(".") } else { p };
        std::fs::canonicalize(p).or_else(|_| std::path::absolute(p)).unwrap_or_else(|_| p.to_path_buf())
    };
    let p = match (path.parent(), path.file_name()) {
        (Some(parent), Some(name)) => abs(parent).join(name),
        _ => abs(path),
    };
    let d = abs(dir);
    let (pc, dc): (Vec<_>, Vec<_>) = (p.components().collect(), d.components().collect());
    let common = pc.iter().zip(&dc).take_while(|(a, b)| a == b).count();
    let mut rel = PathBuf::new();
    for _ in common..dc.len() {
        rel.push("..");
    }
    for c in &pc[common..] {
        rel.push(c);
    }
    rel.display().to_string()
}

#[cfg(test)]
mod tests {
    use super::{keep_finished, pathdiff};
    use jpp_sim::bench::TrialRecord;
    use std::path::Path;

    #[test]
    fn a_failed_trial_keeps_the_ones_before_it() {
        let dir = tempfile::tempdir().unwrap();
        let record = |trial| TrialRecord {
            suite: "stack".into(),
            trial,
            seed: 7,
            planner: "joint".into(),
            planner_seed: 0,
            place_clutter: 0,
            steps: vec![],
            sequence: 5,
        };
        let path = dir.path().join("trials.partial.json");
        let err = keep_finished(&path, &[record(0), record(1)], "stack trial 2", anyhow::anyhow!("no scene"));
        let text = format!("{err:#}");
        assert!(text.starts_with("stack trial 2 failed; the 2 trials finished before it are in"), "{text}");
        assert!(text.ends_with("no scene"), "{text}");
        let kept: Vec<TrialRecord> = serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
        assert_eq!(kept.iter().map(|r| r.trial).collect::<Vec<_>>(), [0, 1]);
        // Where they cannot be written either, the error says so.
        let nowhere = dir.path().join("missing/trials.json");
        let text = format!("{:#}", keep_finished(&nowhere, &[record(0)], "stack trial 1", anyhow::anyhow!("x")));
        assert!(text.contains("could not be saved either"), "{text}");
    }

    #[test]
    fn report_links_are_relative_to_the_report() {
        assert_eq!(pathdiff(Path::new("docs/results/a.png"), Path::new("docs")), "results/a.png");
        assert_eq!(pathdiff(Path::new("out/bench/a.png"), Path::new("docs")), "../out/bench/a.png");
        assert_eq!(pathdiff(Path::new("out/a.png"), Path::new("")), "out/a.png");
        // A `..` in the report's folder is the folder above, not a name:
        // `a/b/..` is `a`, so the plot in `out` is one folder up from it.
        let dir = tempfile::tempdir().unwrap();
        for d in ["a/b", "out"] {
            std::fs::create_dir_all(dir.path().join(d)).unwrap();
        }
        let link = pathdiff(&dir.path().join("out/x.png"), &dir.path().join("a/b/.."));
        assert_eq!(link, "../out/x.png");
        let link = pathdiff(&dir.path().join("a/b/../../out/x.png"), &dir.path().join("a"));
        assert_eq!(link, "../out/x.png");
    }
}
