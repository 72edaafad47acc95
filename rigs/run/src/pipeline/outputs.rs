//! The steps after a run: each writes or prints one thing from the
//! [`RunResult`]. Nothing already written is lost when a later step fails
//! (summary.json comes first).

use std::borrow::Cow;
use std::path::Path;

use super::execute::{run_inprocess, RunResult};
use super::plan::{Output, Prepared};
use crate::assess::run::Asked;
use crate::spec::{Mode, RunSpec};
use crate::summary::Summary;
use crate::trace::RunTrace;

/// What the output steps read: a finished run, or a replay of one.
pub struct Finished<'a> {
    /// The folder the steps write into (its trace.rrd is the run's).
    pub dir: &'a Path,
    pub spec: &'a RunSpec,
    /// The run's summary; a replay has none (it judges no timing).
    pub summary: Option<&'a Summary>,
    /// The trace in memory, if the run kept it (else the folder's trace.rrd).
    pub trace: Option<&'a RunTrace>,
    /// What the scenario asks to judge, if it has `[expect]` or `[test]`.
    pub asked: Option<Asked>,
    /// The mode the run ran in (`None`: a replay).
    pub mode: Option<Mode>,
}

impl<'a> Finished<'a> {
    /// A run of the pipeline.
    pub fn of_run(result: &'a RunResult, p: &'a Prepared) -> Self {
        Finished {
            dir: &result.dir,
            spec: &p.spec,
            summary: Some(&result.summary),
            trace: result.trace.as_ref(),
            asked: p.tables.as_ref().map(|(expect, test)| expect.asked(test)),
            mode: Some(p.opts.mode),
        }
    }

    /// The trace: in memory, or read back from the folder's trace.rrd.
    fn trace(&self) -> anyhow::Result<Cow<'a, RunTrace>> {
        Ok(match self.trace {
            Some(t) => Cow::Borrowed(t),
            None => Cow::Owned(crate::trace::trace_from_rrd(&self.dir.join("trace.rrd"))?),
        })
    }

    fn summary(&self, step: Output) -> anyhow::Result<&'a Summary> {
        self.summary
            .ok_or_else(|| anyhow::anyhow!("{step:?} needs the run's summary (a replay has none)"))
    }
}

/// Run every step of `steps` on `run`, in order.
pub fn write_outputs(run: &Finished, steps: &[Output]) -> anyhow::Result<()> {
    for step in steps {
        write_output(run, *step)?;
    }
    Ok(())
}

fn write_output(run: &Finished, step: Output) -> anyhow::Result<()> {
    let (dir, spec) = (run.dir, run.spec);
    match step {
        Output::SummaryJson => run.summary(step)?.write(&dir.join("summary.json"))?,
        Output::Mdf4 => {
            crate::export::mdf4::export_run(dir, &dir.join("trace.mf4"))?;
        }
        Output::Csv => {
            let trace = run.trace()?;
            crate::export::write_csv(&trace, dir)?;
        }
        Output::Figure => {
            let trace = run.trace()?;
            let mut baseline_spec = spec.clone();
            baseline_spec.controller = "none".into();
            let (baseline, _) = run_inprocess(&baseline_spec)?;
            let title = format!("{}: {} vs none", spec.scenario, spec.controller);
            let runs: Vec<(&str, &RunTrace)> =
                vec![("none", &baseline), (spec.controller.as_str(), &trace)];
            crate::export::plot_run(
                &dir.join("figure.png"),
                &title,
                &runs,
                &crate::export::PlotOptions::around_event(&trace, 1.0, 3.0),
            )?;
        }
        Output::PrintSummary => crate::report::print_run_summary(run.summary(step)?, dir),
        Output::Assessments { print } => {
            let Some(asked) = &run.asked else {
                return Ok(());
            };
            let summary = run.summary.map(serde_json::to_value).transpose()?;
            let verdicts =
                crate::assess::run::judge_run(dir, spec, run.mode, summary.as_ref(), asked);
            if print {
                crate::expect::assessed::print(&verdicts);
            }
            crate::assess::run::write_assess_json(dir, &verdicts)?;
        }
    }
    Ok(())
}
