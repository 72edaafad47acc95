//! The steps after a run: each writes or prints one thing from the
//! [`RunResult`]. Nothing already written is lost when a later step fails
//! (summary.json comes first).

use super::execute::{run_inprocess, RunResult};
use super::plan::{Output, Prepared};
use crate::trace::RunTrace;

/// Run every step of `steps` on `result`, in order.
pub fn write_outputs(result: &RunResult, p: &Prepared, steps: &[Output]) -> anyhow::Result<()> {
    for step in steps {
        write_output(result, p, *step)?;
    }
    Ok(())
}

fn write_output(result: &RunResult, p: &Prepared, step: Output) -> anyhow::Result<()> {
    let (dir, spec, summary) = (&result.dir, &p.spec, &result.summary);
    match step {
        Output::SummaryJson => summary.write(&dir.join("summary.json"))?,
        Output::Mdf4 => {
            crate::export::mdf4::export_run(dir, &dir.join("trace.mf4"))?;
        }
        Output::Csv => {
            let trace = result.trace()?;
            crate::export::write_csv(&trace, dir)?;
        }
        Output::Figure => {
            let trace = result.trace()?;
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
        Output::PrintSummary => crate::report::print_run_summary(summary, dir),
        Output::Assessments { print } => {
            let Some((expect, test)) = &p.tables else {
                return Ok(());
            };
            let verdicts = crate::assess::run::judge_run(
                dir,
                spec,
                p.opts.mode,
                &serde_json::to_value(summary)?,
                &expect.asked(test),
            );
            if print {
                crate::expect::assessed::print(&verdicts);
            }
            crate::assess::run::write_assess_json(dir, &verdicts)?;
        }
    }
    Ok(())
}
