//! What `rig search` tells: `search.json` (what was varied, every candidate
//! with its margin — the landscape —, the smallest failing case, the
//! confirmations, the boundary), the table on the terminal, the boundary
//! figure, and `rig search merge` for partitioned searches.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use serde::{Deserialize, Serialize};
use serde_json::Value;

use super::boundary::Boundary;
use super::eval::{Evaluation, Target};
use super::explore::Tried;
use super::shrink::Shrunk;
use super::space::{Knob, Space};
use crate::suite::partition::Partition;
use crate::suite::report::Status;
use rig_run::error::bad;

/// Format tag of `search.json`.
pub const FORMAT: &str = "clutch-hil search 1";

/// A confirmation on the real processes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Confirmation {
    pub what: String,
    pub case_file: String,
    pub mode: String,
    pub status: Status,
    /// The expectations failed there too.
    pub failed: bool,
    #[serde(default)]
    pub failures: Vec<String>,
    pub run_dir: Option<String>,
    /// Lockstep only: its metrics equal the in-process candidate's, bit for bit.
    pub metrics_equal_inprocess: Option<bool>,
    #[serde(default)]
    pub metrics: Value,
    /// The run as `rig test` reported it (for `--html`; not in search.json).
    #[serde(skip)]
    pub result: Option<Box<crate::suite::report::TestResult>>,
}

impl Confirmation {
    /// Compares with the in-process metrics (lockstep must agree exactly).
    pub fn with_inprocess(mut self, inprocess: &Option<Value>, what: &str) -> Confirmation {
        if self.what.is_empty() {
            self.what = what.to_string();
        }
        if self.mode == "lockstep" {
            self.metrics_equal_inprocess = inprocess.as_ref().map(|m| *m == self.metrics);
        }
        self
    }
}

/// `search.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SearchReport {
    pub format: String,
    pub command: String,
    pub scenario: String,
    pub controller: String,
    pub base_sets: Vec<String>,
    pub seed: u64,
    pub budget: usize,
    /// `--strategy` (search.json files from before it: guided).
    #[serde(default = "super::strategy::Strategy::before_strategies")]
    pub strategy: super::strategy::Strategy,
    pub partition: Partition,
    #[serde(default)]
    pub merged_partitions: Vec<Partition>,
    pub knobs: Vec<Knob>,
    /// The scenario unperturbed.
    pub nominal: Evaluation,
    /// `--time` ran out before the budget.
    pub timed_out: bool,
    /// Every candidate, by index: the margin landscape.
    pub tried: Vec<Tried>,
    pub shrunk: Option<Shrunk>,
    pub case_file: Option<String>,
    /// In-process metrics of the shrunk case.
    pub case_metrics: Option<Value>,
    pub confirmations: Vec<Confirmation>,
    pub boundary: Option<Boundary>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub note: Option<String>,
    pub search_s: f64,
    pub wall_s: f64,
}

impl SearchReport {
    pub fn new(
        target: &Target,
        space: &Space,
        seed: u64,
        partition: Partition,
        command: &str,
        nominal: Evaluation,
    ) -> SearchReport {
        SearchReport {
            format: FORMAT.into(),
            command: command.into(),
            scenario: target.scenario.clone(),
            controller: target.controller.clone().unwrap_or_default(),
            base_sets: target.base_sets.clone(),
            seed,
            budget: 0,
            strategy: Default::default(),
            partition,
            merged_partitions: vec![],
            knobs: space.knobs.clone(),
            nominal,
            timed_out: false,
            tried: vec![],
            shrunk: None,
            case_file: None,
            case_metrics: None,
            confirmations: vec![],
            boundary: None,
            note: None,
            search_s: 0.0,
            wall_s: 0.0,
        }
    }

    /// A failing candidate was found (or the scenario fails unperturbed).
    /// The confirmation runs as a test report (`rig search --html`), with
    /// the search's outcome in words above it.
    pub fn as_suite(&self) -> (crate::suite::report::SuiteReport, Vec<String>) {
        use crate::suite::report::{Counts, SuiteReport};
        let tests: Vec<_> = self
            .confirmations
            .iter()
            .filter_map(|c| c.result.as_deref().cloned())
            .collect();
        let failing = self.tried.iter().filter(|t| t.eval.fails).count();
        let mut intro = vec![format!(
            "rig search {} / {}: {} candidates tried, {failing} failing{}",
            self.scenario,
            self.controller,
            self.tried.len(),
            if self.nominal.fails {
                " (the unperturbed scenario fails too)"
            } else {
                ""
            }
        )];
        if let Some(f) = &self.case_file {
            intro.push(format!(
                "smallest failing case: {f}; the confirmation runs below"
            ));
        }
        (
            SuiteReport {
                format: crate::suite::report::FORMAT.into(),
                partition: None,
                merged_partitions: vec![],
                suite_size: tests.len(),
                mode_override: None,
                started_utc: String::new(),
                duration_s: self.wall_s,
                counts: Counts::of(&tests),
                tests,
            },
            intro,
        )
    }

    pub fn falsified(&self) -> bool {
        self.nominal.fails || self.tried.iter().any(|t| t.eval.fails)
    }

    pub fn write(&self, path: &Path) -> anyhow::Result<()> {
        let text = serde_json::to_string_pretty(self)? + "\n";
        hil_bus::files::write_atomic(path, text.as_bytes())?;
        Ok(())
    }
}

/// The report on the terminal.
pub fn print(r: &SearchReport, dir: &Path) {
    let knobs = &r.knobs;
    let failing = r.tried.iter().filter(|t| t.eval.fails).count();
    let errors = r.tried.iter().filter(|t| t.eval.error.is_some()).count();
    if let Some(b) = &r.boundary {
        println!(
            "rig search --boundary {}: {} runs",
            b.knobs.join(","),
            b.runs
        );
        for e in &b.edges {
            let at =
                e.at.map(|a| format!("{} = {a}: ", b.knobs[0]))
                    .unwrap_or_default();
            let axis = b.knobs.last().map_or("", String::as_str);
            match (e.last_pass, e.first_fail) {
                (Some(p), Some(f)) => println!("  {at}{axis}: holds up to {p}, fails from {f}"),
                (Some(p), None) => println!("  {at}{axis}: holds over the whole range (to {p})"),
                (None, _) => println!("  {at}{axis}: fails already at its nominal value"),
            }
        }
        if let Some(e) = &b.along_first {
            let (a, other) = (&b.knobs[0], &b.knobs[1]);
            match (e.last_pass, e.first_fail) {
                (Some(p), Some(f)) => {
                    println!("  {a} ({other} at nominal): holds up to {p}, fails from {f}")
                }
                (Some(p), None) => {
                    println!("  {a} ({other} at nominal): holds over the whole range (to {p})")
                }
                (None, _) => println!("  {a}: fails already at its nominal value"),
            }
        }
        if b.non_monotone > 0 {
            println!(
                "  not monotone: {} grid points pass beyond a failing one (see boundary.png)",
                b.non_monotone
            );
        }
    } else {
        println!(
            "rig search {}: {} candidates over {} knobs (seed {}, partition {}){}: {failing} failing, {errors} not runnable, lowest margin {}",
            r.scenario,
            r.tried.len(),
            knobs.len(),
            r.seed,
            r.partition,
            if r.timed_out { ", stopped by --time" } else { "" },
            r.tried
                .iter()
                .map(|t| t.eval.margin)
                .filter(|m| m.is_finite())
                .fold(f64::INFINITY, f64::min)
        );
        match &r.shrunk {
            Some(s) => {
                println!(
                    "  smallest failing case ({} runs to shrink, cost {:.3}):",
                    s.runs, s.cost
                );
                for v in s.point.sets(knobs) {
                    println!("    --set {v}");
                }
                for f in &s.eval.failures {
                    println!("    fails: {f}");
                }
                for (k, v) in &s.passing_neighbours {
                    println!(
                        "    passes at {k} = {}",
                        serde_json::to_string(v).unwrap_or_default()
                    );
                }
            }
            None if failing == 0 => println!("  no candidate failed: the expectations held"),
            None => {}
        }
        if let Some(n) = &r.note {
            println!("  {n}");
        }
    }
    for c in &r.confirmations {
        let agree = match c.metrics_equal_inprocess {
            Some(true) => ", metrics equal the in-process run bit for bit",
            Some(false) => ", METRICS DIFFER from the in-process run",
            None => "",
        };
        println!(
            "  confirmed {} {}: {}{agree}",
            c.mode,
            c.what,
            if c.failed { "fails" } else { c.status.label() }
        );
    }
    if let Some(f) = &r.case_file {
        println!("  regression case: {f} (rig test {f})");
    }
    println!("  report: {}", dir.join("search.json").display());
}

/// The boundary figure.
pub fn plot_boundary(path: &Path, target: &Target, b: &Boundary) -> anyhow::Result<()> {
    let cells: Vec<rig_run::export::MapCell> = b
        .cells
        .iter()
        .map(|c| (c.x, c.y, c.margin, c.fails))
        .collect();
    let edge: Vec<(f64, f64)> = b
        .edges
        .iter()
        .map(|e| match e.at {
            Some(at) => (at, e.last_pass.unwrap_or(f64::NAN)),
            None => (e.last_pass.unwrap_or(f64::NAN), f64::NAN),
        })
        .collect();
    let stem = Path::new(&target.scenario)
        .file_stem()
        .map_or(target.scenario.clone(), |s| {
            s.to_string_lossy().into_owned()
        });
    let title = format!(
        "{stem}: tolerance boundary ({})",
        target
            .controller
            .as_deref()
            .unwrap_or("scenario's controller")
    );
    let labels = match b.knobs.as_slice() {
        [a] => (a.as_str(), "robustness margin (of each bound's scale)"),
        [a, c] => (a.as_str(), c.as_str()),
        _ => ("", ""),
    };
    let x_edge = b.along_first.as_ref().and_then(|e| e.last_pass);
    rig_run::export::plot_map(path, &title, labels, &cells, &edge, x_edge)
}

/// What `rig search merge` was asked.
#[derive(Debug, Clone)]
pub struct MergeRequest {
    /// search.json files of the partitions.
    pub reports: Vec<PathBuf>,
    /// Write the merged report here.
    pub json: Option<PathBuf>,
}

/// Joins partition reports of one search: the same scenario, seed, budget
/// and knobs, disjoint slices. The smallest failing case is the cheapest of
/// the slices' shrunk cases.
pub fn merge_reports(parts: &[(String, SearchReport)]) -> anyhow::Result<SearchReport> {
    let (first_name, first) = parts.first().ok_or_else(|| bad("no reports to merge"))?;
    let mut out = first.clone();
    out.merged_partitions = vec![];
    out.tried.clear();
    out.confirmations.clear();
    out.shrunk = None;
    out.case_file = None;
    out.case_metrics = None;
    for (name, p) in parts {
        let same = p.scenario == first.scenario
            && p.seed == first.seed
            && p.budget == first.budget
            && p.strategy == first.strategy
            && p.knobs == first.knobs
            && p.base_sets == first.base_sets
            && p.partition.n == first.partition.n;
        if !same {
            return Err(bad(format!(
                "{name}: not a slice of the same search as {first_name} (scenario, seed, budget, strategy, knobs and N must match)"
            )));
        }
        if out.merged_partitions.contains(&p.partition) {
            return Err(bad(format!(
                "{name}: partition {} given twice",
                p.partition
            )));
        }
        out.merged_partitions.push(p.partition);
        out.tried.extend(p.tried.iter().cloned());
        out.confirmations.extend(p.confirmations.iter().cloned());
        out.timed_out |= p.timed_out;
        out.search_s = out.search_s.max(p.search_s);
        if let Some(s) = &p.shrunk {
            let better = out.shrunk.as_ref().is_none_or(|o| {
                (s.point.perturbed(&p.knobs), s.cost) < (o.point.perturbed(&p.knobs), o.cost)
            });
            if better {
                out.shrunk = Some(s.clone());
                out.case_file = p.case_file.clone();
                out.case_metrics = p.case_metrics.clone();
            }
        }
    }
    out.merged_partitions.sort_by_key(|p| p.k);
    out.tried.sort_by_key(|t| t.index);
    let missing: Vec<String> = (1..=first.partition.n)
        .filter(|k| !out.merged_partitions.iter().any(|p| p.k == *k))
        .map(|k| format!("{k}/{}", first.partition.n))
        .collect();
    out.note = (!missing.is_empty()).then(|| format!("missing partitions: {}", missing.join(", ")));
    Ok(out)
}

/// `rig search merge`.
pub fn merge(m: MergeRequest) -> anyhow::Result<ExitCode> {
    let parts: Vec<(String, SearchReport)> = m
        .reports
        .iter()
        .map(|p| {
            let text = std::fs::read_to_string(p)
                .map_err(|e| bad(format!("{}: cannot read: {e}", p.display())))?;
            let r: SearchReport = serde_json::from_str(&text)
                .map_err(|e| bad(format!("{}: not a search.json: {e}", p.display())))?;
            Ok((p.display().to_string(), r))
        })
        .collect::<anyhow::Result<_>>()?;
    let merged = merge_reports(&parts)?;
    let dir = m
        .json
        .as_ref()
        .and_then(|p| p.parent())
        .map_or(PathBuf::from("."), Path::to_path_buf);
    if let Some(p) = &m.json {
        merged.write(p)?;
    }
    print(&merged, &dir);
    Ok(if merged.falsified() {
        ExitCode::from(rig_run::error::EXIT_FAILED)
    } else {
        ExitCode::SUCCESS
    })
}
