//! A run's trace against a golden recording (`[expect] golden`), or the
//! golden rewritten from it (`--update-golden`).

use std::path::Path;

use serde_json::Value;

use rig_run::expect::{Check, CheckStatus};

/// The run's trace against a golden recording, signal by signal (as
/// `rig inspect --diff`).
pub(super) fn check_golden(g: &rig_run::expect::Golden, trace: &Path, update: bool) -> Check {
    let expectation = format!(
        "trace.rrd == golden {} (rel_tol {:e}, abs_tol {:e})",
        g.shown, g.rel_tol, g.abs_tol
    );
    if update {
        if let Some(parent) = g.path.parent() {
            let _ = std::fs::create_dir_all(parent);
        }
        return match std::fs::copy(trace, &g.path) {
            Ok(_) => Check {
                expectation,
                measured: Value::from("updated"),
                status: CheckStatus::Pass,
                message: format!(
                    "golden {} rewritten from this run (--update-golden)",
                    g.path.display()
                ),
            },
            Err(e) => Check::new(
                expectation,
                Value::Null,
                false,
                format!("--update-golden: cannot write {}: {e}", g.path.display()),
            ),
        };
    }
    let read = |p: &Path| {
        viewer::rrd::read_trace(p).map_err(|e| {
            format!(
                "{}: {}",
                p.display(),
                plant_rt::params::one_line(&format!("{e:#}"))
            )
        })
    };
    let (a, b) = match (read(trace), read(&g.path)) {
        (Ok(a), Ok(b)) => (a, b),
        (Err(e), _) | (_, Err(e)) => {
            return Check::new(
                expectation,
                Value::Null,
                false,
                format!("cannot compare: {e}"),
            )
        }
    };
    let mut d = viewer::diff::diff(&a, &b, g.rel_tol, g.abs_tol);
    // The loops' timing reports (realtime and lockstep only) and the bus
    // bookkeeping (`/bus/*`: the senders' own clocks, unstamped in-process)
    // are not signals.
    let signal = |entity: &str| !entity.starts_with("/timing") && !entity.starts_with("/bus");
    d.series.retain(|s| signal(&s.entity));
    d.missing_in_a.retain(|m| signal(m));
    d.missing_in_b.retain(|m| signal(m));
    let differing: Vec<&viewer::diff::SeriesDiff> = d.differing().collect();
    let measured = Value::from(format!(
        "{} of {} series differ",
        differing.len(),
        d.series.len()
    ));
    if d.is_equal() {
        return Check::new(expectation, measured, true, String::new());
    }
    let mut why: Vec<String> = differing
        .iter()
        .take(3)
        .map(|s| match s.worst {
            Some(w) if s.out_of_tolerance > 0 => format!(
                "{}/{}: max |Δ| {:e} at {:.3} s",
                s.entity,
                s.series,
                s.max_abs_diff,
                w.sim_time_ns as f64 * 1e-9
            ),
            _ => format!(
                "{}/{}: {} vs {} samples",
                s.entity, s.series, s.len_a, s.len_b
            ),
        })
        .collect();
    if differing.len() > 3 {
        why.push(format!("{} more", differing.len() - 3));
    }
    if !d.missing_in_a.is_empty() || !d.missing_in_b.is_empty() {
        why.push(format!(
            "{} series only in the run, {} only in the golden",
            d.missing_in_b.len(),
            d.missing_in_a.len()
        ));
    }
    Check::new(expectation, measured, false, why.join("; "))
}
