//! One run in its mode ([`execute`]: in process, lockstep and realtime
//! alike), and many ([`run_many`]).

use std::path::{Path, PathBuf};
use std::time::Instant;

use crate::error::bad;
use crate::metrics::Analysis;
use crate::orchestrate::RunOptions;
use crate::spec::{Mode, RunSpec};
use crate::summary::{Outcome, Summary, TraceInfo};
use crate::trace::RunTrace;

/// What one run produced: its summary (not yet written) and, in process,
/// its trace in memory (the IPC modes' trace is in `dir/trace.rrd`).
pub struct RunResult {
    pub summary: Summary,
    pub trace: Option<RunTrace>,
    pub dir: PathBuf,
}

/// Run `spec` in `opts.mode` into `dir` (which exists): run.json, trace.rrd
/// and the summary. In process the run is in this thread; lockstep and
/// realtime start the processes ([`crate::orchestrate::run`]).
pub fn execute(spec: &RunSpec, dir: &Path, opts: &RunOptions) -> anyhow::Result<RunResult> {
    let started = Instant::now();
    match opts.mode {
        Mode::Realtime | Mode::Lockstep => Ok(RunResult {
            summary: crate::orchestrate::run(spec, dir, opts)?,
            trace: None,
            dir: dir.to_path_buf(),
        }),
        Mode::Inprocess => {
            let (summary, trace) = run_inprocess_into(spec, dir, started, opts.live.as_deref())?;
            Ok(RunResult {
                summary,
                trace: Some(trace),
                dir: dir.to_path_buf(),
            })
        }
    }
}

/// The folder `out` names, or runs/<what>-<time>/; made, or bad input.
pub fn out_dir(out: &Option<PathBuf>, what: &str) -> anyhow::Result<PathBuf> {
    let dir = match out {
        Some(d) => d.clone(),
        None => PathBuf::from("runs").join(format!("{what}-{}", crate::ui::timestamp())),
    };
    std::fs::create_dir_all(&dir)
        .map_err(|e| bad(format!("--out {}: cannot create: {e}", dir.display())))?;
    Ok(dir)
}

/// One in-process run with its metrics and warnings, nothing written.
pub fn run_inprocess(spec: &RunSpec) -> anyhow::Result<(RunTrace, Analysis)> {
    let trace = crate::inprocess::run(spec, 1)?;
    let analysis = trace.analyse(spec);
    Ok((trace, analysis))
}

/// The run in this process, its run.json, trace.rrd and summary. A plant
/// model that could not step ends the run there: its trace is written, the
/// fault recorded.
fn run_inprocess_into(
    spec: &RunSpec,
    dir: &Path,
    started: Instant,
    live: Option<&str>,
) -> anyhow::Result<(Summary, RunTrace)> {
    // The processes' runs write it in `orchestrate` (they read it).
    spec.write_run_json(dir)?;
    let (trace, failure) = crate::inprocess::run_recorded(spec, 1, None)?;
    let analysis = trace.analyse(spec);
    let mut s = Summary::of_inprocess(spec, &trace, analysis).map_err(bad)?;
    if let Some(detail) = failure {
        s.faults.push(crate::summary::Fault {
            // The tick it could not step over: the last one recorded.
            t_s: trace.plant.len().saturating_sub(1) as f64 * spec.params.sim.tick_s,
            process: crate::summary::Process::Plant,
            kind: crate::summary::FaultKind::ModelFailed,
            detail: detail.clone(),
        });
        s.outcome = Outcome::Failed;
        s.outcome_reason = Some(detail);
    }
    let (samples, live) = crate::trace::write_rrd(
        &trace,
        &dir.join("trace.rrd"),
        &format!("{}-{}", spec.scenario, spec.controller),
        // Named like a realtime run's: scenario / controller / mode / time.
        &viewer::trace::recording_name(
            &spec.scenario,
            &spec.controller,
            "inprocess",
            &crate::ui::timestamp(),
        ),
        live,
        spec.trace.figure_copies,
    )?;
    s.trace = TraceInfo {
        path: "trace.rrd".into(),
        samples,
        dropped: 0,
        topics: Default::default(),
        live,
    };
    s.wall_s = started.elapsed().as_secs_f64();
    Ok((s, trace))
}

/// Runs of several specs: in process spread over the cores (nothing
/// written), lockstep and realtime one after another, each into its own
/// folder below `dir` (its summary.json written); in the order of `specs`.
pub fn run_many(
    specs: &[RunSpec],
    mode: Mode,
    dir: &Path,
) -> anyhow::Result<Vec<(RunTrace, Analysis)>> {
    match mode {
        Mode::Inprocess => {
            let threads = std::thread::available_parallelism()
                .map_or(1, |n| n.get())
                .min(specs.len().max(1));
            let mut results: Vec<Option<anyhow::Result<(RunTrace, Analysis)>>> =
                (0..specs.len()).map(|_| None).collect();
            std::thread::scope(|scope| {
                let chunks: Vec<_> = results
                    .chunks_mut(specs.len().div_ceil(threads))
                    .enumerate()
                    .collect();
                let size = specs.len().div_ceil(threads);
                for (ci, chunk) in chunks {
                    scope.spawn(move || {
                        for (j, slot) in chunk.iter_mut().enumerate() {
                            *slot = Some(run_inprocess(&specs[ci * size + j]));
                        }
                    });
                }
            });
            results
                .into_iter()
                .map(|r| r.expect("every slot ran"))
                .collect()
        }
        Mode::Lockstep | Mode::Realtime => specs
            .iter()
            .enumerate()
            .map(|(i, s)| {
                let sub = dir.join(format!("{:02}-{}", i, s.controller));
                std::fs::create_dir_all(&sub)?;
                let opts = RunOptions {
                    quiet: true,
                    ..RunOptions::new(mode)
                };
                let summary = crate::orchestrate::run(s, &sub, &opts)?;
                summary.write(&sub.join("summary.json"))?;
                let trace = crate::trace::trace_from_rrd(&sub.join("trace.rrd"))?;
                Ok((
                    trace,
                    Analysis {
                        metrics: summary.metrics,
                        warnings: summary.warnings,
                    },
                ))
            })
            .collect(),
    }
}
