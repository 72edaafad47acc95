//! `rig search`: falsify a scenario's `[expect]` over a space of timing and
//! fault perturbations, shrink the failure to the smallest case, keep it as
//! a regression scenario, and confirm it on the real processes.
//!
//! - [`space`]: the knobs (`[search]` table or the default link-fault space)
//! - [`eval`]: one candidate, run in process and judged with its margin
//! - [`explore`]: the candidates run and when to stop; the `guided`
//!   strategy (sampling, then margin-guided mutation); partitions
//! - [`strategy`]: `--strategy cmaes|guided|random` (cmaes the default);
//!   [`cmaes`] its optimizer
//! - [`bench`]: `rig search bench`, the falsification benchmark's table
//! - [`shrink`]: fewest knobs, then smallest magnitudes
//! - [`boundary`]: `--boundary A[,B]`, bisection and the pass/fail map
//! - [`regress`]: the regression scenario file
//! - [`report`]: `search.json`, the table, `rig search merge`

pub mod bench;
pub mod boundary;
pub mod cmaes;
pub mod eval;
pub mod explore;
pub mod regress;
pub mod report;
pub mod shrink;
pub mod space;
pub mod strategy;

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use serde_json::Value;

use crate::suite::collect;
use crate::suite::partition::Partition;
use crate::suite::report::Status;
use crate::suite::runner::{self, RunConfig};
use eval::Target;
use explore::{Budget, Point};
use report::{Confirmation, SearchReport};
use rig_run::error::bad;
use rig_run::spec::{Mode, RunSpec};

/// Default budget when neither `--budget` nor `[search] budget` gives one.
pub const DEFAULT_BUDGET: usize = 200;

/// What `rig search` was asked (the command line's flags, `cli/search_cmd.rs`).
#[derive(Debug, Clone)]
pub struct SearchRequest {
    /// Scenario file with an [expect] table (and optionally [search]).
    pub scenario: String,
    pub controller: Option<String>,
    /// Override a parameter of every candidate: KEY=VALUE (repeatable).
    pub sets: Vec<String>,
    /// Candidates to run (default: [search] budget, else 200).
    pub budget: Option<usize>,
    /// Stop after this much wall time [s] (then not deterministic: how many ran depends on the machine).
    pub time: Option<f64>,
    /// Seed of the search (default: [search] seed, else 0).
    pub seed: Option<u64>,
    /// How candidates are picked: cmaes (CMA-ES on the robustness margin),
    /// guided (sparse sampling, then mutation of the closest) or random
    /// (every knob uniform: the baseline).
    pub strategy: strategy::Strategy,
    /// Threads (default: one per core).
    pub jobs: Option<usize>,
    /// Output folder (default: runs/search-<scenario>-<UTC time>/).
    pub out: Option<PathBuf>,
    /// Instead of falsifying: the tolerance boundary of one or two knobs (KEY[,KEY]).
    pub boundary: Vec<String>,
    /// Grid points per knob of the boundary map (default 41 for one knob, 11 for two).
    pub grid: Option<usize>,
    /// Re-run the smallest failing case (and boundary points) on the real processes:
    /// lockstep (default), realtime[:N], or none.
    pub confirm: String,
    /// Run slice K of N (see `rig search merge`).
    pub partition: Option<Partition>,
    pub quiet: bool,
    /// Write the outcome and the confirmation runs as one self-contained HTML page.
    pub html: Option<PathBuf>,
}

/// `--confirm`: where and how often.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ConfirmPlan {
    pub mode: Option<Mode>,
    pub runs: usize,
}

impl std::str::FromStr for ConfirmPlan {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let (mode, n) = match s.split_once(':') {
            Some((m, n)) => (
                m,
                n.parse::<usize>()
                    .ok()
                    .filter(|n| *n >= 1)
                    .ok_or_else(|| format!("--confirm {s}: N must be a whole number >= 1"))?,
            ),
            None => (s, 1),
        };
        let mode = match mode.parse::<Mode>() {
            _ if mode == "none" => None,
            Ok(m) if m.runs_processes() => Some(m),
            _ => {
                return Err(format!(
                    "--confirm: expected lockstep, realtime[:N] or none, got \"{mode}\""
                ))
            }
        };
        Ok(ConfirmPlan { mode, runs: n })
    }
}

/// `rig search`.
pub fn cmd(a: SearchRequest) -> anyhow::Result<ExitCode> {
    let confirm = check_flags(&a)?;
    // Everything is read and checked before anything runs.
    let (target, space) = load(&a.scenario, a.controller.as_deref(), &a.sets)?;
    let axes = boundary_axes(&a.boundary, &space)?;
    let stem = Path::new(&a.scenario)
        .file_stem()
        .map_or(a.scenario.clone(), |s| s.to_string_lossy().into_owned());
    let dir = rig_run::pipeline::out_dir(&a.out, &format!("search-{stem}"))?;
    let _ = hil_bus::shutdown::install();
    let s = Search {
        seed: a.seed.unwrap_or(space.seed),
        partition: a.partition.unwrap_or(Partition { k: 1, n: 1 }),
        jobs: a
            .jobs
            .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get())),
        // As a user types it (not the binary's absolute path).
        command: std::iter::once("rig".to_string())
            .chain(std::env::args().skip(1))
            .collect::<Vec<_>>()
            .join(" "),
        started: Instant::now(),
        a: &a,
        target: &target,
        space: &space,
        dir: &dir,
        confirm,
    };
    let nominal = target.evaluate(&[]);
    if let Some(e) = &nominal.error {
        anyhow::bail!("the scenario itself does not run: {e}");
    }
    let mut rep = SearchReport::new(
        &target,
        &space,
        s.seed,
        s.partition,
        &s.command,
        nominal.clone(),
    );
    if !axes.is_empty() {
        s.boundary(&axes, &mut rep)?;
        s.finish(&mut rep, false)?;
        return Ok(ExitCode::SUCCESS);
    }
    s.falsify(nominal.fails, &mut rep)?;
    s.finish(&mut rep, true)?;
    Ok(if rep.falsified() {
        ExitCode::from(rig_run::error::EXIT_FAILED)
    } else {
        ExitCode::SUCCESS
    })
}

/// The flags checked before anything is read; the `--confirm` plan.
fn check_flags(a: &SearchRequest) -> anyhow::Result<ConfirmPlan> {
    if a.jobs == Some(0) {
        return Err(bad("--jobs: must be at least 1"));
    }
    if a.budget == Some(0) {
        return Err(bad("--budget: must be at least 1"));
    }
    if let Some(t) = a.time {
        if !(t.is_finite() && t > 0.0) {
            return Err(bad(format!(
                "--time: must be a positive number of seconds, got {t}"
            )));
        }
    }
    if a.grid.is_some_and(|n| n < 2) {
        return Err(bad("--grid: at least 2 points per knob"));
    }
    a.confirm.parse().map_err(bad)
}

/// `--boundary`'s knobs as indices of the space's (one or two).
fn boundary_axes(keys: &[String], space: &space::Space) -> anyhow::Result<Vec<usize>> {
    let axes: Vec<usize> = keys
        .iter()
        .map(|k| {
            space.knobs.iter().position(|x| &x.key == k).ok_or_else(|| {
                bad(format!(
                    "--boundary {k}: not a knob of the search space (knobs: {})",
                    space
                        .knobs
                        .iter()
                        .map(|x| x.key.as_str())
                        .collect::<Vec<_>>()
                        .join(", ")
                ))
            })
        })
        .collect::<Result<_, _>>()?;
    if axes.len() > 2 {
        return Err(bad("--boundary: one or two knobs"));
    }
    Ok(axes)
}

/// One `rig search`, checked and ready.
struct Search<'a> {
    a: &'a SearchRequest,
    target: &'a Target,
    space: &'a space::Space,
    dir: &'a Path,
    confirm: ConfirmPlan,
    seed: u64,
    partition: Partition,
    jobs: usize,
    command: String,
    started: Instant,
}

impl Search<'_> {
    /// `--boundary`: the tolerance boundary of the knobs, each edge point
    /// confirmed on the real processes, and its map.
    fn boundary(&self, axes: &[usize], rep: &mut SearchReport) -> anyhow::Result<()> {
        let (target, space) = (self.target, self.space);
        let b = boundary::study(target, &space.knobs, axes, self.a.grid, self.jobs).map_err(bad)?;
        if self.confirm.mode.is_some() {
            for edge in &b.edges {
                for (what, x) in [
                    ("last pass", edge.last_pass),
                    ("first fail", edge.first_fail),
                ] {
                    let Some(x) = x else { continue };
                    let mut p = Point::default()
                        .with(axes[axes.len() - 1], Some(space::KnobValue::Float(x)));
                    if let (Some(at), 2) = (edge.at, axes.len()) {
                        p = p.with(axes[0], Some(space::KnobValue::Float(at)));
                    }
                    let name = format!("boundary-{}", rep.confirmations.len());
                    rep.confirmations.push(confirm_case(
                        target,
                        space,
                        &p,
                        self.dir,
                        &name,
                        what,
                        self.confirm,
                        &self.command,
                    )?);
                }
            }
        }
        report::plot_boundary(&self.dir.join("boundary.png"), target, &b)?;
        rep.boundary = Some(b);
        Ok(())
    }

    /// The search itself, then the worst failure shrunk, kept as a case
    /// file and confirmed on the real processes.
    fn falsify(&self, nominal_fails: bool, rep: &mut SearchReport) -> anyhow::Result<()> {
        let (a, target, space) = (self.a, self.target, self.space);
        let budget = Budget {
            candidates: a.budget.or(space.budget).unwrap_or(DEFAULT_BUDGET),
            time_s: a.time,
            stop_at_first: false,
        };
        let bar = if a.quiet {
            indicatif::ProgressBar::hidden()
        } else {
            rig_run::ui::progress_bar(
                budget.candidates.div_ceil(self.partition.n) as u64,
                "search",
            )
        };
        let (tried, timed_out) = strategy::search(
            a.strategy,
            target,
            &space.knobs,
            self.seed,
            budget,
            self.partition,
            self.jobs,
            &|tried| {
                bar.set_position(tried.len() as u64);
                bar.set_message(explore::progress_line(tried));
            },
        );
        bar.finish_and_clear();
        rep.budget = budget.candidates;
        rep.strategy = a.strategy;
        rep.timed_out = timed_out;
        rep.search_s = self.started.elapsed().as_secs_f64();
        if nominal_fails {
            rep.note =
                Some("the scenario fails without any perturbation: nothing to shrink".into());
        } else if let Some(worst) = explore::worst_failure(&tried) {
            let s = shrink::shrink(target, &space.knobs, &worst.point, &worst.eval);
            self.keep_case(&s, rep)?;
            rep.shrunk = Some(s);
        }
        rep.tried = tried;
        Ok(())
    }

    /// The shrunk failure as `case.toml` (a regression test), and its
    /// confirmation runs.
    fn keep_case(&self, s: &shrink::Shrunk, rep: &mut SearchReport) -> anyhow::Result<()> {
        let target = self.target;
        let sets = s.point.sets(&self.space.knobs);
        let all_sets: Vec<String> = target.base_sets.iter().chain(&sets).cloned().collect();
        let text = regress::case_toml(
            &target.scenario,
            target.controller.as_deref(),
            &all_sets,
            &regress::Provenance {
                command: &self.command,
                values: &sets,
                failures: &s.eval.failures,
            },
        )?;
        let case_path = self.dir.join("case.toml");
        regress::write(&case_path, &text)?;
        rep.case_file = Some(case_path.display().to_string());
        rep.case_metrics = target.metrics(&sets).ok();
        if let Some(mode) = self.confirm.mode {
            for i in 0..self.confirm.runs {
                let c = run_case(
                    &case_path,
                    &self.dir.join(format!("confirm-{}-{i}", mode.name())),
                    mode,
                )?;
                let what = format!(
                    "smallest failing case, run {} of {}",
                    i + 1,
                    self.confirm.runs
                );
                rep.confirmations
                    .push(c.with_inprocess(&rep.case_metrics, &what));
            }
        }
        Ok(())
    }

    /// search.json, the printed outcome and, with `--html` (a falsifying
    /// search only), the HTML page.
    fn finish(&self, rep: &mut SearchReport, html: bool) -> anyhow::Result<()> {
        rep.wall_s = self.started.elapsed().as_secs_f64();
        rep.write(&self.dir.join("search.json"))?;
        if !self.a.quiet {
            report::print(rep, self.dir);
        }
        if let (Some(p), true) = (&self.a.html, html) {
            let (suite, intro) = rep.as_suite();
            crate::suite::html::write_with(&suite, p, &intro)
                .map_err(|e| anyhow::anyhow!("--html {e:#}"))?;
            if !self.a.quiet {
                println!("report: {}", p.display());
            }
        }
        Ok(())
    }
}

/// The target and space of a scenario, every knob checked at both ends of
/// its range (an unknown key or a value the rig rejects is bad input).
pub fn load(
    scenario: &str,
    controller: Option<&str>,
    sets: &[String],
) -> anyhow::Result<(Target, space::Space)> {
    let (spec, tables) = RunSpec::resolve_with_tables(scenario, controller, sets)?;
    let Some((expect, options)) = rig_run::expect::parse_tables(
        &tables.file,
        tables.expect.as_ref(),
        tables.test.as_ref(),
        false,
    )?
    else {
        return Err(bad(format!(
            "{}: expect: no [expect] table: nothing for rig search to falsify",
            tables.file
        )));
    };
    if expect.baseline.is_some() {
        return Err(bad(format!(
            "{}: expect.baseline: rig search does not compare candidates with a baseline recording; search a copy of the file without it",
            tables.file
        )));
    }
    if options.kill.is_some() {
        return Err(bad(format!(
            "{}: test.kill: rig search runs candidates in process, where no process can be killed",
            tables.file
        )));
    }
    let spec_json = serde_json::to_value(&spec)?;
    let scenario_value = |key: &str| -> Option<toml::Value> {
        match rig_run::expect::lookup(&spec_json, &rig_run::spec::spec_path(key))? {
            Value::Number(n) if n.is_i64() => n.as_i64().map(toml::Value::Integer),
            Value::Number(n) => n.as_f64().map(toml::Value::Float),
            Value::String(s) => Some(toml::Value::String(s.clone())),
            _ => None,
        }
    };
    let space = space::parse(&tables.file, tables.search.as_ref(), &scenario_value)?;
    let target = Target {
        scenario: scenario.to_string(),
        controller: controller.map(String::from),
        base_sets: sets.to_vec(),
        expect,
    };
    for k in &space.knobs {
        for v in k.extremes() {
            target.spec(&[k.assignment(&v)]).map_err(|e| {
                bad(format!(
                    "{}: search.{}: {} (at {})",
                    tables.file,
                    k.key,
                    e.reason,
                    k.assignment(&v)
                ))
            })?;
        }
    }
    Ok((target, space))
}

/// One confirmation run of a scenario file through `rig test`'s runner.
fn run_case(path: &Path, out: &Path, mode: Mode) -> anyhow::Result<Confirmation> {
    let case = collect::load(path, 0, &[], false)?;
    let cfg = RunConfig {
        mode_override: Some(mode),
        sets: vec![],
        retries: 0,
        out: out.to_path_buf(),
        update_golden: false,
        live: None,
        against: None,
    };
    let r = runner::run_test(&case, &cfg);
    Ok(Confirmation {
        what: String::new(),
        case_file: path.display().to_string(),
        mode: mode.name().into(),
        status: r.status,
        failed: matches!(r.status, Status::Fail),
        failures: r.failures.clone(),
        run_dir: r.run_dir.clone(),
        metrics_equal_inprocess: None,
        metrics: r.metrics.clone(),
        result: Some(Box::new(r)),
    })
}

/// Writes a boundary point as a case file and confirms it `plan.runs` times
/// (aggregated: how many of the runs failed).
#[allow(clippy::too_many_arguments)]
fn confirm_case(
    target: &Target,
    space: &space::Space,
    p: &Point,
    dir: &Path,
    name: &str,
    what: &str,
    plan: ConfirmPlan,
    command: &str,
) -> anyhow::Result<Confirmation> {
    let sets = p.sets(&space.knobs);
    let all: Vec<String> = target.base_sets.iter().chain(&sets).cloned().collect();
    let ev = target.evaluate(&sets);
    let text = regress::case_toml(
        &target.scenario,
        target.controller.as_deref(),
        &all,
        &regress::Provenance {
            command,
            values: &sets,
            failures: &ev.failures,
        },
    )?;
    let path = dir.join(format!("{name}.toml"));
    regress::write(&path, &text)?;
    let mode = plan.mode.expect("called with a mode");
    let inprocess = target.metrics(&sets).ok();
    let mut runs = Vec::new();
    for i in 0..plan.runs {
        runs.push(run_case(
            &path,
            &dir.join(format!("{name}-{}-{i}", mode.name())),
            mode,
        )?);
    }
    let failed = runs.iter().filter(|r| r.failed).count();
    let mut c = runs
        .pop()
        .expect("at least one run")
        .with_inprocess(&inprocess, what);
    c.what = format!(
        "{what} ({}): failed {failed} of {}",
        sets.join(" "),
        plan.runs
    );
    Ok(c)
}

impl Target {
    /// `metrics` of a candidate's in-process summary.json, as written.
    pub fn metrics(&self, sets: &[String]) -> anyhow::Result<Value> {
        let spec = self.spec(sets)?;
        let (trace, analysis) = rig_run::pipeline::run_inprocess(&spec)?;
        let s = rig_run::summary::Summary::of_inprocess(&spec, &trace, analysis)
            .map_err(anyhow::Error::msg)?;
        Ok(eval::as_written(&s)?
            .get("metrics")
            .cloned()
            .unwrap_or(Value::Null))
    }
}
