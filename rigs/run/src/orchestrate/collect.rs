//! Phase 3: the summary — timing from the final reports, the trace's counts
//! from the logger's status, metrics and warnings recomputed from the
//! recording, RT knobs requested vs obtained from the processes' files.

use std::path::Path;

use hil_bus::process::ProcessStatus;
use hil_bus::timing::TimingSummary;
use hil_core::topology::TaskId;

use super::{Rig, Watched};
use crate::spec::RunSpec;
use crate::summary::{
    DmaLatency, Fault, FaultKind, Process, RtBlock, Summary, TimingBlock, TraceInfo,
};

/// Assembles `summary.json` of a run that has been stopped.
pub(super) fn collect(mut rig: Rig, w: Watched, spec: &RunSpec, dir: &Path) -> Summary {
    let mut s = Summary::new(spec, rig.mode.name());
    // The ECU host sends its counts once its ECU has stopped.
    s.remote = rig
        .remote
        .take()
        .map(|b| b.finish(std::time::Duration::from_secs(3)));
    s.outcome = w.outcome;
    s.wall_s = rig.wall0.elapsed().as_secs_f64();
    s.rt = Some(rt_block(&rig, spec, dir));
    let reports = &rig.reports;
    // The plant loop runs from the common start time to its final report.
    s.loop_wall_s = reports
        .get(&(TaskId::Plant as u32))
        .filter(|r| r.is_final == 1 && r.header.sent_ns > rig.start_mono_ns)
        .map(|r| (r.header.sent_ns - rig.start_mono_ns) as f64 * 1e-9)
        .or(w.loop_wall_s);
    let tick_s = spec.params.sim.tick_s;
    s.external = rig.observer.finish(
        |k| reports.contains_key(&(k as u32)),
        tick_s,
        (w.sim_tick + 1) as f64 * tick_s,
    );
    let report_of = |k: TaskId| reports.get(&(k as u32)).map(TimingSummary::from);
    let plant = report_of(TaskId::Plant);
    s.timing = Some(TimingBlock {
        e2e_latency_us: plant.and_then(|p| p.e2e_latency_us),
        plant,
        actuator: report_of(TaskId::Actuator),
        controller: report_of(TaskId::Controller),
        links: Default::default(),
    });
    trace_and_metrics(&mut s, spec, dir);
    s.faults.extend(w.faults);
    external_verdict(&mut s, w.sim_tick as f64 * tick_s);
    s.faults.sort_by(|a, b| a.t_s.total_cmp(&b.t_s));
    if w.interrupted {
        s.faults.push(Fault {
            t_s: w.sim_tick as f64 * spec.params.sim.tick_s,
            process: Process::Rig,
            kind: FaultKind::Interrupted,
            detail: "Ctrl-C".into(),
        });
    }
    drop(rig.lock);
    s
}

/// What the external processes did to the run's verdict: one that
/// connected but had nothing accepted makes the run `refused` (a fault
/// `external-refused`, the reason on one line); one that stopped delivering
/// for good keeps its `external-silent` fault and gets an `external-stopped`
/// warning (the metrics after that are of the fail-safe, not of it).
fn external_verdict(s: &mut Summary, end_t_s: f64) {
    if let Some(reason) = crate::external::refusal(&s.external) {
        for r in s.external.iter().filter(|r| r.accepted == 0) {
            s.faults.push(Fault {
                t_s: end_t_s,
                process: r.process,
                kind: FaultKind::ExternalRefused,
                detail: format!(
                    "{} received, {} rejected, 0 accepted",
                    r.received, r.rejected
                ),
            });
        }
        if s.outcome == crate::summary::Outcome::Completed {
            s.outcome = crate::summary::Outcome::Refused;
            s.outcome_reason = Some(reason);
        }
    }
    for r in &s.external {
        // The last silence that never ended.
        let last = s
            .faults
            .iter()
            .filter(|f| {
                f.process == r.process
                    && matches!(
                        f.kind,
                        FaultKind::ExternalSilent | FaultKind::ExternalResumed
                    )
            })
            .max_by(|a, b| a.t_s.total_cmp(&b.t_s));
        if let Some(f) = last.filter(|f| f.kind == FaultKind::ExternalSilent && r.accepted > 0) {
            let detail = format!(
                "the external {} stopped delivering: silent from t = {:.3} s to the end (its last accepted message answered t = {}): metrics after that measure the fail-safe, not it",
                r.process,
                f.t_s,
                r.last_accepted_t_s
                    .map_or("-".into(), |t| format!("{t:.3} s"))
            );
            s.warnings.push(crate::metrics::Warning {
                kind: crate::metrics::warning::EXTERNAL_STOPPED.into(),
                detail,
            });
        }
    }
}

/// The trace, its counts and the metrics recomputed from it.
fn trace_and_metrics(s: &mut Summary, spec: &RunSpec, dir: &Path) {
    let status_path = dir.join("viewer.json");
    let mut problems: Vec<String> = Vec::new();
    // Read through the type the logger wrote it with: a missing or damaged
    // file is a `trace-incomplete` warning naming it, never counts of 0.
    let status = match viewer::process::read_status(&status_path) {
        Ok(st) => Some(st),
        Err(e) => {
            let why = match &e {
                hil_bus::files::ReadError::Io { .. } => "the logger wrote no status",
                hil_bus::files::ReadError::Parse { .. } => "the logger's status is damaged",
            };
            problems.push(format!(
                "{e}: {why}, the trace counts (summary.trace) are unknown"
            ));
            None
        }
    };
    let topics = status
        .as_ref()
        .map(|st| trace_topics(dir, st))
        .unwrap_or_default();
    s.trace = TraceInfo {
        path: "trace.rrd".into(),
        samples: status.as_ref().map_or(0, |st| st.samples),
        dropped: topics.values().map(|t| t.dropped).sum(),
        topics,
        live: status.as_ref().and_then(|st| st.live.clone()),
    };
    // One pass over the recording: the metrics, the link ages and the
    // fail-safe episodes, never the whole decoded trace (an hour's run).
    match crate::read_back::read(&dir.join("trace.rrd"), spec) {
        Ok(read) => {
            match read.analysis {
                Ok(a) => {
                    s.metrics = a.metrics;
                    s.warnings = a.warnings;
                }
                // Said, not swallowed: the metrics stay null.
                Err(e) => problems.push(format!(
                    "metrics not computed from the recording: {}",
                    plant_rt::params::one_line(&format!("{e:#}"))
                )),
            }
            // Link ages from the consumption map and the senders' own clocks.
            if let Some(timing) = s.timing.as_mut() {
                match read.links {
                    Ok(Some(links)) => timing.links = crate::links::LinksBlock::from_map(links),
                    Ok(None) => problems.push(
                        "the recording has no consumption map (/bus/*): no link ages (summary.timing.links)".into(),
                    ),
                    Err(e) => problems.push(format!(
                        "link ages (summary.timing.links) not measured: {}",
                        plant_rt::params::one_line(&format!("{e:#}"))
                    )),
                }
            }
            s.faults
                .extend(failsafe_faults(&read.failsafe_onsets, spec));
        }
        Err(e) => s.faults.push(Fault {
            t_s: 0.0,
            process: Process::Viewer,
            kind: FaultKind::TraceUnreadable,
            detail: plant_rt::params::one_line(&format!("{e:#}")),
        }),
    }
    s.warnings
        .extend(problems.into_iter().map(|detail| crate::metrics::Warning {
            kind: crate::metrics::warning::TRACE_INCOMPLETE.into(),
            detail,
        }));
}

/// Every fail-safe episode of the actuator in the recording, as a fault.
/// One time for the event, everywhere: on the plant's clock, like every
/// other fault — the plant tick the actuator had seen at its first
/// fail-safe step (the consumption map; its own tick before it saw any),
/// which is also what the `failsafe` warning says. The actuator's own tick
/// (where `/actuator failsafe` shows it) is in the detail. Every episode,
/// not just the first: an early one (a stalled controller) must not hide
/// the one a death causes.
fn failsafe_faults(onsets: &[crate::read_back::FailsafeOnset], spec: &RunSpec) -> Vec<Fault> {
    onsets
        .iter()
        .map(|o| {
            let own_s = o.own_s;
            Fault {
                t_s: o
                    .plant_tick_seen
                    .map_or(own_s, |k| k as f64 * spec.params.sim.tick_s),
                process: Process::Actuator,
                kind: FaultKind::Failsafe,
                detail: format!(
                    "watchdog: no command within the timeout (the actuator's own time {own_s:.3} s)"
                ),
            }
        })
        .collect()
}

/// `summary.rt`: knobs requested vs obtained per process and every warning
/// the processes wrote (the OS refusing an RT knob: `rt-<p>.json`; a peer
/// that stopped answering: `status-<p>.json`), never parsed from their logs.
fn rt_block(rig: &Rig, spec: &RunSpec, dir: &Path) -> RtBlock {
    let mut obtained = std::collections::BTreeMap::new();
    let mut warnings: Vec<String> = Vec::new();
    for p in hil_core::tasks::names() {
        // Read through the type that wrote it; a damaged file is a warning
        // naming it, never silently absent.
        match hil_bus::process::read_rt_obtained(dir, p) {
            Ok(Some(o)) => {
                warnings.extend(o.warnings.iter().map(|w| format!("{p}: warning: {w}")));
                obtained.insert(p.to_string(), o);
            }
            Ok(None) => {}
            Err(e) => warnings.push(format!("{p}: warning: unreadable: {e}")),
        }
        match ProcessStatus::read(dir, p) {
            Ok(Some(st)) => {
                warnings.extend(st.warnings.iter().map(|w| format!("{p}: warning: {w}")))
            }
            Ok(None) => {}
            Err(e) => warnings.push(format!("{p}: warning: unreadable status: {e}")),
        }
    }
    if let Some(v) = &rig.viewer_obtained {
        obtained.insert("viewer".into(), v.clone());
    }
    warnings.extend(
        rig.control_failures
            .iter()
            .map(|e| format!("rig: warning: {e}")),
    );
    if rig.mode == crate::spec::Mode::Realtime {
        warnings.extend(
            crate::host_noise::warnings(std::path::Path::new("/sys"))
                .into_iter()
                .map(|w| format!("host: warning: {w}")),
        );
    }
    let cpu_dma_latency_us = match &rig.dma_latency {
        None => None,
        Some(Ok(g)) => Some(DmaLatency {
            requested: Some(g.latency_us),
            held: true,
        }),
        Some(Err(e)) => {
            warnings.push(format!("rig: warning: {e}"));
            Some(DmaLatency {
                requested: spec.timing.cpu_dma_latency(),
                held: false,
            })
        }
    };
    RtBlock {
        requested: spec
            .timing
            .requested()
            .into_iter()
            .map(|(p, t)| (p.to_string(), t))
            .collect(),
        obtained,
        lockstep_wait: spec.timing.lockstep_wait.name().to_string(),
        cpu_dma_latency_us,
        warnings,
        instance: rig.instance.clone(),
        default: None,
    }
}

/// `summary.trace.topics`: per topic, the sender's own count of messages
/// sent (`status-<process>.json`; a killed sender wrote none, then the
/// numbering the logger saw, `viewer.json` `topics.*.sent_seen`), what the
/// logger wrote, and the difference.
fn trace_topics(
    dir: &std::path::Path,
    viewer_status: &viewer::process::Status,
) -> std::collections::BTreeMap<String, crate::summary::TopicTrace> {
    let mut sender_counts = std::collections::BTreeMap::<String, u64>::new();
    for p in hil_core::tasks::names() {
        // An unreadable status file is already a warning ([`rt_block`]).
        if let Ok(Some(st)) = ProcessStatus::read(dir, p) {
            sender_counts.extend(st.sent);
        }
    }
    let mut out = std::collections::BTreeMap::new();
    for (name, t) in &viewer_status.topics {
        // A restarted sender's status file holds only its last life's count.
        let sent = match sender_counts.get(name) {
            Some(&n) if t.restarts == 0 => n.max(t.sent_seen),
            _ => t.sent_seen,
        };
        out.insert(
            name.clone(),
            crate::summary::TopicTrace {
                sent,
                logged: t.logged,
                dropped: sent.saturating_sub(t.logged),
            },
        );
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::metrics::warning::TRACE_INCOMPLETE;

    fn incomplete(s: &Summary) -> Vec<&str> {
        s.warnings
            .iter()
            .filter(|w| w.kind == TRACE_INCOMPLETE)
            .map(|w| w.detail.as_str())
            .collect()
    }

    /// A missing or damaged viewer.json is a `trace-incomplete` warning
    /// naming it, never silently counts of 0.
    #[test]
    fn a_missing_or_damaged_viewer_json_is_a_warning_naming_it() {
        let spec = RunSpec::resolve("tip-in", None, &[]).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("viewer.json");
        let mut s = Summary::new(&spec, "lockstep");
        trace_and_metrics(&mut s, &spec, dir.path());
        let w = incomplete(&s);
        assert!(
            w.iter().any(
                |d| d.starts_with(&format!("{}: cannot read", path.display()))
                    && d.contains("the logger wrote no status")
            ),
            "{w:?}"
        );
        std::fs::write(&path, "{\"samples\": 12, \"topics\": ").unwrap();
        let mut s = Summary::new(&spec, "lockstep");
        trace_and_metrics(&mut s, &spec, dir.path());
        let w = incomplete(&s);
        assert!(
            w.iter()
                .any(|d| d.starts_with(&format!("{}: not valid", path.display()))
                    && d.contains("summary.trace")),
            "{w:?}"
        );
        assert_eq!(s.trace.samples, 0);
    }
}
