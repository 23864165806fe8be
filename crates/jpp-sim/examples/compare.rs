//! Two runs of the same benchmark trials, compared trial by trial: the
//! check after a `sweep` with a setting changed (`out=FILE` of each), or
//! of two planners' records. Trials are matched by suite, scene seed,
//! trial and planner seed (`jpp_sim::report::compare`); it prints the
//! steps each run placed, per scene seed, the trials only one of them
//! placed more of with the exact sign test, and how every step ended.
//!
//! ```sh
//! cargo run --release -p jpp-sim --example compare -- base_1.json,base_2.json new_1.json,new_2.json
//! ```
//!
//! Arguments: FIRST SECOND, each a comma-separated list of JSON files of
//! trial records (as `sweep … out=FILE` and `jpp bench`'s `trials.json`
//! write them). Each side must hold one planner's records; `planner=NAME`
//! keeps only that planner's on both sides, `planners=A,B` planner A's on
//! the first and B's on the second (joint against sequential from one
//! `trials.json`, given as both sides), and `suite=NAME` only that
//! suite's trials (the counts are over every suite in the files).

use jpp_sim::bench::TrialRecord;
use jpp_sim::report::compare;

fn load(files: &str, planner: Option<&str>, suite: Option<&str>) -> anyhow::Result<Vec<TrialRecord>> {
    let mut out = vec![];
    for f in files.split(',').filter(|f| !f.is_empty()) {
        let text = std::fs::read_to_string(f).map_err(|e| anyhow::anyhow!("cannot read {f}: {e}"))?;
        let records: Vec<TrialRecord> =
            serde_json::from_str(&text).map_err(|e| anyhow::anyhow!("{f} is not a list of trial records: {e}"))?;
        out.extend(
            records
                .into_iter()
                .filter(|r| planner.is_none_or(|p| r.planner == p) && suite.is_none_or(|s| r.suite == s)),
        );
    }
    Ok(out)
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [first, second, rest @ ..] = args.as_slice() else {
        anyhow::bail!("usage: compare FIRST.json[,…] SECOND.json[,…] [planner=NAME | planners=A,B] [suite=NAME]");
    };
    let (mut planners, mut suite) = ([None, None], None);
    for kv in rest {
        match kv.split_once('=') {
            Some(("planner", v)) => planners = [Some(v); 2],
            Some(("planners", v)) => match v.split_once(',') {
                Some((x, y)) => planners = [Some(x), Some(y)],
                None => anyhow::bail!("planners=A,B names two planners, got {v}"),
            },
            Some(("suite", v)) => suite = Some(v),
            _ => anyhow::bail!("unknown setting {kv}"),
        }
    }
    let (a, b) = (load(first, planners[0], suite)?, load(second, planners[1], suite)?);
    let c = compare(&a, &b)?;
    if c.pairs == 0 {
        anyhow::bail!("no trial is in both runs ({} and {} records)", a.len(), b.len());
    }
    let pct = |n: usize, d: usize| 100.0 * n as f64 / d.max(1) as f64;
    println!(
        "{} trials in both ({} only in the first, {} only in the second, not compared)",
        c.pairs, c.unmatched[0], c.unmatched[1]
    );
    println!(
        "placed: first {} of {} ({:.1} %), second {} of {} ({:.1} %)",
        c.placed[0],
        c.steps[0],
        pct(c.placed[0], c.steps[0]),
        c.placed[1],
        c.steps[1],
        pct(c.placed[1], c.steps[1])
    );
    let seeds: Vec<String> = c.by_seed.iter().map(|(s, [x, y])| format!("{s}: {x} / {y}")).collect();
    println!("per scene seed (first / second): {}", seeds.join(", "));
    println!(
        "trial by trial: the first placed more in {}, the second in {}; exact sign test, two-sided, p = {:.2e}",
        c.more[0],
        c.more[1],
        c.p_value()
    );
    // A scene planned under several planner seeds is one independent unit.
    println!(
        "scene by scene ({} scenes, planner seeds added up): the first placed more in {}, the second in {}; \
         p = {:.2e} (the one to read where the runs hold several planner seeds)",
        c.scenes,
        c.scene_more[0],
        c.scene_more[1],
        c.scene_p_value()
    );
    println!("\n| how a step ended | first | second |\n|---|---|---|");
    let mut outcomes: Vec<_> = c.outcomes.iter().collect();
    outcomes.sort_by_key(|(k, v)| (*k != "placed", std::cmp::Reverse(v[0] + v[1])));
    for (k, [x, y]) in outcomes {
        println!("| {k} | {x} | {y} |");
    }
    Ok(())
}
