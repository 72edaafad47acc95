//! `rig search bench DIR`: the falsification benchmark, ARCH-COMP's way.
//!
//! Every requirement file of DIR (`*.toml`, each with `[expect]` and
//! `[search]`) is searched with each strategy for N seeds (0 .. N−1, the
//! same for every strategy), each search stopping at its first falsifying
//! candidate or at the budget. Per requirement and strategy the table gives
//! the falsification rate (falsified runs / N) and, over the falsified runs
//! (ARCH-COMP's convention), the median and mean number of simulations to
//! the first falsification, with the wall time of all N runs.
//!
//! `--partition K/N` takes every N-th (requirement, strategy, seed) run;
//! `rig search bench merge` joins the slices' `bench.json` into one table.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use serde::{Deserialize, Serialize};

use super::explore::{self, Budget};
use super::space::Knob;
use super::strategy::{self, Strategy};
use crate::suite::partition::Partition;
use rig_run::error::bad;

/// Format tag of `bench.json`.
pub const FORMAT: &str = "clutch-hil search bench 1";

/// What `rig search bench` was asked.
#[derive(Debug, Clone)]
pub struct BenchRequest {
    /// Folder of requirement files (e.g. rigs/falsification).
    pub dir: PathBuf,
    /// Seeds per requirement and strategy.
    pub runs: usize,
    /// Simulations per search (ARCH-COMP: 1500).
    pub budget: usize,
    /// Strategies to compare.
    pub strategies: Vec<Strategy>,
    /// Only these requirements (file stems, e.g. CL3,CL4).
    pub only: Vec<String>,
    /// Threads per search (default: one per core).
    pub jobs: Option<usize>,
    /// Run slice K of N of the (requirement, strategy, seed) runs.
    pub partition: Option<Partition>,
    /// Output folder for bench.json and bench.md (default: runs/search-bench-<UTC time>/).
    pub out: Option<PathBuf>,
    pub quiet: bool,
}

/// What `rig search bench merge` was asked.
#[derive(Debug, Clone)]
pub struct MergeRequest {
    pub reports: Vec<PathBuf>,
    /// Output folder for the joined bench.json and bench.md (default: .).
    pub out: Option<PathBuf>,
}

/// One requirement of the benchmark.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Requirement {
    /// The file's stem (CL1, …).
    pub name: String,
    pub file: String,
    pub description: String,
    pub knobs: usize,
    /// The unperturbed scenario's margin (> 0: it holds nominally).
    pub nominal_margin: f64,
}

/// One search of the benchmark.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BenchRun {
    pub requirement: String,
    pub strategy: Strategy,
    pub seed: u64,
    pub falsified: bool,
    /// Simulations up to and including the first falsifying one.
    pub simulations_to_first: Option<usize>,
    /// Simulations run (the budget, or up to the end of the generation
    /// with the first falsification).
    pub simulations: usize,
    /// The smallest normalised margin seen.
    pub closest_margin: f64,
    /// The first falsifying candidate's values (`{key: value}`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub falsified_by: Option<serde_json::Map<String, serde_json::Value>>,
    pub wall_s: f64,
}

/// One row of the table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Row {
    pub requirement: String,
    pub strategy: Strategy,
    pub runs: usize,
    pub falsified: usize,
    /// Over the falsified runs.
    pub median_simulations: Option<f64>,
    pub mean_simulations: Option<f64>,
    /// Of all runs of the row.
    pub wall_s: f64,
}

/// `bench.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BenchReport {
    pub format: String,
    pub command: String,
    pub budget: usize,
    pub runs_per_strategy: usize,
    pub strategies: Vec<Strategy>,
    pub partition: Partition,
    #[serde(default)]
    pub merged_partitions: Vec<Partition>,
    pub requirements: Vec<Requirement>,
    pub runs: Vec<BenchRun>,
    pub rows: Vec<Row>,
}

/// `rig search bench`.
pub fn cmd(a: BenchRequest) -> anyhow::Result<ExitCode> {
    let dir = a.dir.clone();
    if a.runs == 0 || a.budget == 0 || a.jobs == Some(0) {
        return Err(bad("--runs, --budget and --jobs: at least 1"));
    }
    if a.strategies.is_empty() {
        return Err(bad("--strategies: at least one"));
    }
    // Every requirement read and checked before anything runs.
    let files = requirement_files(&dir, &a.only)?;
    let mut loaded = Vec::new();
    for f in &files {
        let (target, space) = super::load(&f.display().to_string(), None, &[])?;
        loaded.push((f.clone(), target, space));
    }
    let jobs = a
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let partition = a.partition.unwrap_or(Partition { k: 1, n: 1 });
    let out = rig_run::pipeline::out_dir(&a.out, "search-bench")?;
    let _ = hil_bus::shutdown::install();
    let command = std::iter::once("rig".to_string())
        .chain(std::env::args().skip(1))
        .collect::<Vec<_>>()
        .join(" ");
    let mut requirements = Vec::new();
    let mut runs = Vec::new();
    let mut job = 0usize;
    for (file, target, space) in &loaded {
        let name = stem(file);
        let nominal = target.evaluate(&[]);
        if let Some(e) = &nominal.error {
            return Err(bad(format!(
                "{}: the scenario does not run: {e}",
                file.display()
            )));
        }
        requirements.push(Requirement {
            name: name.clone(),
            file: file.display().to_string(),
            description: description_of(file),
            knobs: space.knobs.len(),
            nominal_margin: nominal.margin,
        });
        for &strategy in &a.strategies {
            for seed in 0..a.runs as u64 {
                let mine = partition.contains(job);
                job += 1;
                if !mine {
                    continue;
                }
                if hil_bus::shutdown::requested() {
                    anyhow::bail!("interrupted");
                }
                let r = one_search(&a, &name, strategy, seed, target, space, jobs);
                runs.push(r);
            }
        }
    }
    let mut rep = BenchReport {
        format: FORMAT.into(),
        command,
        budget: a.budget,
        runs_per_strategy: a.runs,
        strategies: a.strategies.clone(),
        partition,
        merged_partitions: vec![],
        requirements,
        runs,
        rows: vec![],
    };
    rep.rows = rows(&rep);
    write(&rep, &out)?;
    if !a.quiet {
        print!("{}", markdown(&rep));
        println!("bench: {}", out.join("bench.json").display());
    }
    Ok(ExitCode::SUCCESS)
}

/// One search of the benchmark: `strategy` from `seed` up to the first
/// falsification or the budget, summarised (and reported unless quiet).
fn one_search(
    a: &BenchRequest,
    name: &str,
    strategy: Strategy,
    seed: u64,
    target: &super::eval::Target,
    space: &super::space::Space,
    jobs: usize,
) -> BenchRun {
    let started = Instant::now();
    let (tried, _) = strategy::search(
        strategy,
        target,
        &space.knobs,
        seed,
        Budget {
            candidates: a.budget,
            time_s: None,
            stop_at_first: true,
        },
        Partition { k: 1, n: 1 },
        jobs,
        &|_| {},
    );
    let r = summarise(
        name,
        strategy,
        seed,
        &space.knobs,
        &tried,
        started.elapsed().as_secs_f64(),
    );
    if !a.quiet {
        println!(
            "{name:<6} {:<7} seed {seed:<3} {}",
            strategy.name(),
            match r.simulations_to_first {
                Some(n) => format!("falsified at simulation {n}"),
                None => format!(
                    "not falsified in {} (closest margin {:+.4})",
                    r.simulations, r.closest_margin
                ),
            }
        );
    }
    r
}

/// The `*.toml` files of `dir`, sorted (CL1, CL2, …, CL10 by number).
fn requirement_files(dir: &Path, only: &[String]) -> anyhow::Result<Vec<PathBuf>> {
    let entries = std::fs::read_dir(dir)
        .map_err(|e| bad(format!("{}: cannot read the folder: {e}", dir.display())))?;
    let mut files: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .filter(|p| only.is_empty() || only.contains(&stem(p)))
        .collect();
    files.sort_by_key(|p| natural_key(&stem(p)));
    for o in only {
        if !files.iter().any(|f| &stem(f) == o) {
            return Err(bad(format!("--only {o}: no {o}.toml in {}", dir.display())));
        }
    }
    if files.is_empty() {
        return Err(bad(format!(
            "{}: no requirement files (*.toml)",
            dir.display()
        )));
    }
    Ok(files)
}

fn stem(p: &Path) -> String {
    p.file_stem()
        .map_or_else(String::new, |s| s.to_string_lossy().into_owned())
}

/// `CL10` after `CL9`: letters, then the number.
fn natural_key(s: &str) -> (String, u64, String) {
    let head: String = s.chars().take_while(|c| !c.is_ascii_digit()).collect();
    let digits: String = s[head.len()..]
        .chars()
        .take_while(|c| c.is_ascii_digit())
        .collect();
    let rest = s[head.len() + digits.len()..].to_string();
    (head, digits.parse().unwrap_or(0), rest)
}

fn description_of(file: &Path) -> String {
    std::fs::read_to_string(file)
        .ok()
        .and_then(|t| t.parse::<toml::Table>().ok())
        .and_then(|t| t.get("description")?.as_str().map(String::from))
        .unwrap_or_default()
}

/// One search's outcome: simulations to the first falsification count the
/// candidates in index order (the order a one-thread search runs them).
pub fn summarise(
    requirement: &str,
    strategy: Strategy,
    seed: u64,
    knobs: &[Knob],
    tried: &[explore::Tried],
    wall_s: f64,
) -> BenchRun {
    let first_tried = tried
        .iter()
        .filter(|t| t.eval.fails)
        .min_by_key(|t| t.index);
    let first = first_tried.map(|t| t.index + 1);
    BenchRun {
        requirement: requirement.into(),
        strategy,
        seed,
        falsified: first.is_some(),
        simulations_to_first: first,
        simulations: tried.len(),
        closest_margin: tried
            .iter()
            .map(|t| t.eval.margin)
            .filter(|m| !m.is_nan())
            .fold(f64::INFINITY, f64::min),
        falsified_by: first_tried.map(|t| t.point.named(knobs)),
        wall_s,
    }
}

/// The table: per requirement (in file order) and strategy.
pub fn rows(rep: &BenchReport) -> Vec<Row> {
    let mut out = Vec::new();
    for req in &rep.requirements {
        for &strategy in &rep.strategies {
            let of: Vec<&BenchRun> = rep
                .runs
                .iter()
                .filter(|r| r.requirement == req.name && r.strategy == strategy)
                .collect();
            if of.is_empty() {
                continue;
            }
            let mut sims: Vec<f64> = of
                .iter()
                .filter_map(|r| r.simulations_to_first.map(|n| n as f64))
                .collect();
            sims.sort_by(f64::total_cmp);
            out.push(Row {
                requirement: req.name.clone(),
                strategy,
                runs: of.len(),
                falsified: sims.len(),
                median_simulations: median(&sims),
                mean_simulations: (!sims.is_empty())
                    .then(|| sims.iter().sum::<f64>() / sims.len() as f64),
                wall_s: of.iter().map(|r| r.wall_s).sum(),
            });
        }
    }
    out
}

/// Median of sorted values.
fn median(sorted: &[f64]) -> Option<f64> {
    let n = sorted.len();
    match n {
        0 => None,
        _ if n % 2 == 1 => Some(sorted[n / 2]),
        _ => Some(0.5 * (sorted[n / 2 - 1] + sorted[n / 2])),
    }
}

/// The table as markdown (ARCH-COMP's layout: FR, then simulations).
pub fn markdown(rep: &BenchReport) -> String {
    let mut s = "| requirement | strategy | falsified | median sims | mean sims | wall [s] |\n|---|---|---|---|---|---|\n"
        .to_string();
    let num = |x: Option<f64>| x.map_or("—".to_string(), |v| format!("{v:.1}"));
    for r in &rep.rows {
        s += &format!(
            "| {} | {} | {}/{} | {} | {} | {:.1} |\n",
            r.requirement,
            r.strategy,
            r.falsified,
            r.runs,
            num(r.median_simulations),
            num(r.mean_simulations),
            r.wall_s
        );
    }
    s += &format!(
        "\nbudget {} simulations per run; median and mean over the falsified runs.\n",
        rep.budget
    );
    s
}

fn write(rep: &BenchReport, dir: &Path) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir)?;
    std::fs::write(
        dir.join("bench.json"),
        serde_json::to_string_pretty(rep)? + "\n",
    )?;
    std::fs::write(dir.join("bench.md"), markdown(rep))?;
    Ok(())
}

/// `rig search bench merge`.
pub fn merge(m: MergeRequest) -> anyhow::Result<ExitCode> {
    let mut parts = Vec::new();
    for p in &m.reports {
        let text = std::fs::read_to_string(p)
            .map_err(|e| bad(format!("{}: cannot read: {e}", p.display())))?;
        let r: BenchReport = serde_json::from_str(&text)
            .map_err(|e| bad(format!("{}: not a bench.json: {e}", p.display())))?;
        parts.push((p.display().to_string(), r));
    }
    let merged = merge_reports(&parts)?;
    let out = m.out.unwrap_or_else(|| PathBuf::from("."));
    write(&merged, &out)?;
    print!("{}", markdown(&merged));
    Ok(ExitCode::SUCCESS)
}

/// Joins slices of one benchmark (same budget, runs, strategies and
/// requirements; disjoint partitions).
pub fn merge_reports(parts: &[(String, BenchReport)]) -> anyhow::Result<BenchReport> {
    let (first_name, first) = parts.first().ok_or_else(|| bad("no reports to merge"))?;
    let mut out = first.clone();
    out.runs.clear();
    out.merged_partitions.clear();
    for (name, p) in parts {
        let same = p.budget == first.budget
            && p.runs_per_strategy == first.runs_per_strategy
            && p.strategies == first.strategies
            && p.requirements == first.requirements
            && p.partition.n == first.partition.n;
        if !same {
            return Err(bad(format!(
                "{name}: not a slice of the same benchmark as {first_name} (budget, runs, strategies, requirements and N must match)"
            )));
        }
        if out.merged_partitions.contains(&p.partition) {
            return Err(bad(format!(
                "{name}: partition {} given twice",
                p.partition
            )));
        }
        out.merged_partitions.push(p.partition);
        out.runs.extend(p.runs.iter().cloned());
    }
    out.merged_partitions.sort_by_key(|p| p.k);
    out.rows = rows(&out);
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(req: &str, strategy: Strategy, seed: u64, first: Option<usize>) -> BenchRun {
        BenchRun {
            requirement: req.into(),
            strategy,
            seed,
            falsified: first.is_some(),
            simulations_to_first: first,
            simulations: first.unwrap_or(300),
            closest_margin: if first.is_some() { -0.1 } else { 0.2 },
            falsified_by: None,
            wall_s: 1.0,
        }
    }

    fn report(runs: Vec<BenchRun>) -> BenchReport {
        BenchReport {
            format: FORMAT.into(),
            command: "rig search bench".into(),
            budget: 300,
            runs_per_strategy: 4,
            strategies: vec![Strategy::Random, Strategy::Cmaes],
            partition: Partition { k: 1, n: 1 },
            merged_partitions: vec![],
            requirements: vec![Requirement {
                name: "CL1".into(),
                file: "CL1.toml".into(),
                description: String::new(),
                knobs: 3,
                nominal_margin: 0.5,
            }],
            runs,
            rows: vec![],
        }
    }

    #[test]
    fn rows_count_falsified_runs_and_take_statistics_over_them() {
        let mut rep = report(vec![
            run("CL1", Strategy::Random, 0, Some(10)),
            run("CL1", Strategy::Random, 1, None),
            run("CL1", Strategy::Random, 2, Some(30)),
            run("CL1", Strategy::Random, 3, Some(200)),
            run("CL1", Strategy::Cmaes, 0, None),
        ]);
        rep.rows = rows(&rep);
        let rows = &rep.rows;
        assert_eq!(rows.len(), 2);
        let r = &rows[0];
        assert_eq!((r.runs, r.falsified), (4, 3));
        assert_eq!(r.median_simulations, Some(30.0));
        assert_eq!(r.mean_simulations, Some(80.0));
        assert_eq!(r.wall_s, 4.0);
        assert_eq!((rows[1].falsified, rows[1].median_simulations), (0, None));
        let md = markdown(&rep);
        assert!(
            md.contains("| CL1 | random | 3/4 | 30.0 | 80.0 | 4.0 |"),
            "{md}"
        );
    }

    #[test]
    fn median_of_an_even_count_is_the_midpoint() {
        assert_eq!(median(&[1.0, 3.0, 8.0, 9.0]), Some(5.5));
        assert_eq!(median(&[]), None);
    }

    #[test]
    fn the_first_falsification_is_counted_in_index_order() {
        use super::super::eval::Evaluation;
        use super::super::explore::{Point, Tried};
        let t = |index, fails, margin| Tried {
            index,
            point: Point::default(),
            eval: Evaluation {
                fails,
                margin,
                decided_by: String::new(),
                failures: vec![],
                error: None,
            },
            cost: 0.0,
        };
        // Evaluated in parallel: index 5 finished before index 3.
        let r = summarise(
            "CL1",
            Strategy::Random,
            0,
            &[],
            &[
                t(0, false, 0.3),
                t(5, true, -0.2),
                t(3, true, -0.01),
                t(4, false, 0.1),
            ],
            1.0,
        );
        assert_eq!(r.simulations_to_first, Some(4));
        assert_eq!(r.simulations, 4);
        assert_eq!(r.closest_margin, -0.2);
    }

    #[test]
    fn requirement_files_sort_by_number() {
        let mut v = vec!["CL10", "CL2", "CL1"];
        v.sort_by_key(|s| natural_key(s));
        assert_eq!(v, ["CL1", "CL2", "CL10"]);
    }

    #[test]
    fn slices_merge_into_the_whole_table() {
        let mut a = report(vec![run("CL1", Strategy::Random, 0, Some(10))]);
        a.partition = Partition { k: 1, n: 2 };
        let mut b = report(vec![run("CL1", Strategy::Random, 1, Some(20))]);
        b.partition = Partition { k: 2, n: 2 };
        let m = merge_reports(&[("a".into(), a.clone()), ("b".into(), b)]).unwrap();
        assert_eq!(m.runs.len(), 2);
        assert_eq!(m.rows[0].median_simulations, Some(15.0));
        assert!(merge_reports(&[("a".into(), a.clone()), ("a2".into(), a)]).is_err());
    }
}
