//! A run as a pipeline, below the command line: a [`RunPlan`] (plain values:
//! what `rig run` was asked, or what a test case asks) is [`prepare`]d — the
//! scenario resolved, every option checked before anything runs, the RT
//! default applied, the folder made — then [`execute`]d in its mode (in
//! process, lockstep, realtime: one signature), then each [`Output`] step
//! writes what else was asked (summary.json, MDF4, CSV, figures, the
//! assessments, the printed summary).
//!
//! `rig run` is [`run`]; `rig test` runs each case through the same
//! [`run`]; `rig compare`, `rig paper` and `rig sweep` run many specs
//! through [`run_many`]; `rig search` evaluates candidates with
//! [`run_inprocess`]; `rig replay` judges its replay with the same
//! [`Output`] steps ([`Finished`] without a summary). A new sink (a live
//! view, a report) is one more [`Output`].

mod execute;
mod outputs;
mod plan;

pub use execute::{execute, out_dir, run_inprocess, run_many, RunResult};
pub use outputs::{write_outputs, Finished};
pub use plan::{prepare, Output, Prepared, RunPlan};

use crate::summary::Outcome;

/// `rig run` from a plan: prepare, execute, every output step, the reason
/// of a run that did not complete (also under `quiet`). `Ok(true)` when
/// the run completed.
pub fn run(plan: &RunPlan) -> anyhow::Result<bool> {
    let mut p = prepare(plan)?;
    let mut result = execute(&p.spec, &p.dir, &p.opts)?;
    if let (Some(d), Some(rt)) = (&p.rt_default, result.summary.rt.as_mut()) {
        rt.default = Some(d.clone());
    }
    write_outputs(&Finished::of_run(&result, &p), &p.outputs(plan))?;
    if let Some(reason) = &result.summary.outcome_reason {
        eprintln!("rig: run {}: {reason}", result.summary.outcome);
    }
    if let Some(v) = p.live_viewer.take() {
        v.keep_until_enter();
    }
    Ok(result.summary.outcome == Outcome::Completed)
}
