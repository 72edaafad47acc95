//! `rig replay`: load the recording, re-execute it, write the replayed
//! trace, check it against the recording, report (replay.json), judge it
//! by the scenario's requirements, answer a what-if.

use std::path::PathBuf;

use crate::error::bad as bad_input;
use crate::pipeline::{write_outputs, Finished, Output};
use crate::replay::{load_recording, replay, replay_spec, write_trace, Replayed};
use crate::spec::RunSpec;
use crate::summary::{Outcome, Summary};
use crate::trace::RunTrace;

/// What `rig replay` was asked (the command line's flags, [`crate::cli`]).
#[derive(Debug, Clone)]
pub struct ReplayRequest {
    /// The recorded run's folder (run.json, trace.rrd, summary.json).
    pub run_dir: PathBuf,
    /// Output folder (`None`: RUN_DIR/replay).
    pub out: Option<PathBuf>,
    /// `controller.KEY=VALUE` / `controller=NAME` changes (a what-if).
    pub sets: Vec<String>,
    /// Also write the measured link ages as a `[links.*]` section.
    pub profile: bool,
    pub quiet: bool,
}

/// `replay.json`: what the replay did and whether it equals its recording.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct ReplayReport {
    /// The recorded run's folder.
    pub recording: String,
    /// The recorded spec, replayed equal to the recording.
    pub bit_exact: bool,
    /// Why the replay is not guaranteed bit-exact (a what-if's `--set`).
    pub not_exact: Vec<String>,
    /// The replayed trace equals the recorded one (`rig inspect --diff`).
    pub equals_recording: bool,
    /// Where they differ (at most one line per series).
    pub differences: Vec<String>,
    /// Every recorded step was replayed.
    pub complete: bool,
    pub last_tick: Option<u64>,
    pub not_replayed_steps: usize,
    /// Steps replayed per task.
    pub steps: std::collections::BTreeMap<String, usize>,
    /// The measured age of every link's samples.
    pub links: std::collections::BTreeMap<String, crate::links::LinkAges>,
}

/// A recording read and checked: whole for a run that ran to its end.
struct Recording {
    spec: RunSpec,
    /// The spec is the recorded one (no `--set`).
    exact: bool,
    trace: viewer::rrd::Trace,
    rec: crate::trace::RunTrace,
    /// The run was interrupted: it replays up to its last complete tick.
    interrupted: bool,
    /// The recorded ECU was external (whatever `--set` replaces it by): its
    /// link ages are taken at its steps' actual times.
    external_ecu: bool,
}

/// `rig replay`.
pub fn cmd(a: ReplayRequest) -> anyhow::Result<std::process::ExitCode> {
    let dir = &a.run_dir;
    let Recording {
        spec,
        exact,
        trace: t,
        rec,
        interrupted,
        external_ecu,
    } = load_checked(dir, &a.sets)?;
    let rrd = dir.join("trace.rrd");
    let r = replay(&spec, &rec, exact).map_err(|e| bad_input(format!("{}: {e}", rrd.display())))?;
    // An interrupted run (outcome, or a file without its footer: the logger
    // was stopped) replays up to its last complete tick; a finished run
    // whose steps cannot all be replayed has lost part of its record.
    if !r.complete && !interrupted && t.finished {
        return Err(bad_input(format!(
            "{}: {} recorded steps need samples the recording does not hold: it is incomplete",
            rrd.display(),
            r.not_replayed
        )));
    }
    let out = a.out.clone().unwrap_or_else(|| dir.join("replay"));
    std::fs::create_dir_all(&out)
        .map_err(|e| bad_input(format!("--out {}: cannot create: {e}", out.display())))?;
    let id = format!("replay-{}-{}", spec.scenario, spec.controller);
    let name = viewer::trace::recording_name(
        &spec.scenario,
        &spec.controller,
        if exact { "replay" } else { "replay (what-if)" },
        &crate::ui::timestamp(),
    );
    write_trace(
        &r.trace,
        &out.join("trace.rrd"),
        &id,
        &name,
        spec.trace.figure_copies,
    )?;
    // The replay checks itself as `rig inspect A --diff B` would: a bit-exact
    // replay that differs from its recording is a bug (or a bus that lost a
    // message the recording cannot show), never a silent success.
    let written = viewer::rrd::read_trace(out.join("trace.rrd"))?;
    let differing = differences(&t, &written, r.complete && t.finished);
    let report = report_of(dir, &spec, &rec, external_ecu, &r, differing)?;
    hil_bus::files::write_atomic(
        &out.join("replay.json"),
        (serde_json::to_string_pretty(&report)? + "\n").as_bytes(),
    )?;
    if a.profile {
        let text = crate::links::profile_toml(
            &report.links,
            spec.params.sim.tick_s,
            &dir.display().to_string(),
        );
        std::fs::write(out.join("links-profile.toml"), text)?;
    }
    if !a.quiet {
        print_outcome(&report, &r, &t, exact, &rrd, &out, a.profile);
    }
    drop(written); // the assessments read the replay's file again
    assess_replay(&spec, &r.trace, &out, a.quiet)?;
    // A what-if answers with metrics side by side and the scenario's [expect].
    if !exact {
        let (recorded_spec, _) = replay_spec(dir, &[])?;
        let answer = crate::whatif::answer(&crate::whatif::WhatIf {
            run_dir: dir,
            out: &out,
            sets: &a.sets,
            recorded_spec: &recorded_spec,
            spec: &spec,
            recording: &rec,
            replayed: &r.trace,
            quiet: a.quiet,
        })?;
        if !answer.holds() {
            return Ok(std::process::ExitCode::from(crate::error::EXIT_FAILED));
        }
    }
    // A what-if is meant to differ; a replay of the recorded spec is not.
    if exact && !report.equals_recording {
        return Ok(std::process::ExitCode::from(crate::error::EXIT_FAILED));
    }
    Ok(std::process::ExitCode::SUCCESS)
}

/// `replay.json` of a replay `r` of the recording `rec` of `dir`.
fn report_of(
    dir: &std::path::Path,
    spec: &RunSpec,
    rec: &crate::trace::RunTrace,
    external_ecu: bool,
    r: &Replayed,
    differing: Vec<String>,
) -> anyhow::Result<ReplayReport> {
    let controller_period = spec
        .controller_params
        .period_ticks(spec.params.sim.tick_s)
        .map_err(bad_input)?;
    let verified = differing.is_empty();
    Ok(ReplayReport {
        recording: dir.display().to_string(),
        bit_exact: r.not_exact.is_empty() && verified,
        not_exact: r.not_exact.clone(),
        equals_recording: verified,
        differences: differing,
        complete: r.complete,
        last_tick: r.last_tick,
        not_replayed_steps: r.not_replayed,
        steps: [
            ("plant", r.trace.plant.len()),
            ("actuator", r.trace.actuator.len()),
            ("controller", r.trace.command.len()),
        ]
        .into_iter()
        .map(|(k, n)| (k.to_string(), n))
        .collect(),
        links: crate::links::from_trace(rec, controller_period, external_ecu),
    })
}

/// The run folder's spec (with `sets`), trace and recording, refused as bad
/// input when the recording cannot be replayed or is not whole: a run that
/// ran to its end left a finished file with every plant row its summary
/// counts, anything less is a damaged copy, not a short run.
fn load_checked(dir: &std::path::Path, sets: &[String]) -> anyhow::Result<Recording> {
    if !dir.is_dir() {
        return Err(bad_input(format!("{}: no such run folder", dir.display())));
    }
    let (spec, exact) = replay_spec(dir, sets)?;
    let external_ecu = if exact {
        spec.has_external_controller()
    } else {
        replay_spec(dir, &[])?.0.has_external_controller()
    };
    let rrd = dir.join("trace.rrd");
    if !rrd.exists() {
        return Err(bad_input(format!("{}: no such file", rrd.display())));
    }
    let t = viewer::rrd::read_trace(&rrd)
        .map_err(|e| bad_input(format!("{}: not a readable .rrd: {e:#}", rrd.display())))?;
    if let Some(why) = &t.stopped_early {
        return Err(bad_input(format!(
            "{}: truncated or corrupt ({why}): cannot replay",
            rrd.display()
        )));
    }
    let (rec, bookkept) = load_recording(&t).map_err(|e| {
        bad_input(format!(
            "{}: {}",
            rrd.display(),
            crate::error::one_line_error(&e)
        ))
    })?;
    if !bookkept {
        return Err(bad_input(format!(
            "{}: no consumption map (/bus/*): recorded before bus ABI 2, cannot replay",
            rrd.display()
        )));
    }
    // The run's own summary (none: a run stopped before it wrote one); a
    // damaged one is bad input, not an unknown outcome.
    let summary =
        Summary::read_if_there(&dir.join("summary.json")).map_err(|e| bad_input(e.to_string()))?;
    let outcome = summary.as_ref().map(|s| s.outcome);
    // A refused run (an external process none of whose messages counted)
    // still ran the whole scenario.
    let ran_to_end = |o: Outcome| matches!(o, Outcome::Completed | Outcome::Refused);
    if outcome.is_some_and(ran_to_end) {
        let samples = summary.as_ref().map(|s| s.trace.samples);
        if !t.finished || samples.is_some_and(|n| n != rec.plant.len() as u64) {
            return Err(bad_input(format!(
                "{}: truncated: {} plant rows{}, the run's summary.json says {} (completed)",
                rrd.display(),
                rec.plant.len(),
                if t.finished { "" } else { " and no footer" },
                samples.map_or("-".into(), |n| n.to_string())
            )));
        }
    }
    Ok(Recording {
        spec,
        exact,
        trace: t,
        rec,
        interrupted: outcome.is_some_and(|o| !ran_to_end(o)),
        external_ecu,
    })
}

/// Where the replayed trace differs from the recorded one, one line per
/// series. `whole`: both are complete; otherwise (a file without its
/// footer) they are compared on the rows both hold, since its last
/// messages may lack their bus bookkeeping (cut between the two).
fn differences(
    recorded: &viewer::rrd::Trace,
    replayed: &viewer::rrd::Trace,
    whole: bool,
) -> Vec<String> {
    let check = viewer::diff(recorded, replayed, 0.0, 0.0);
    check
        .differing()
        .filter(|d| whole || d.out_of_tolerance > 0)
        .map(|d| match &d.worst {
            Some(w) => format!(
                "{}: {} differs at sim_time {:.3} s ({} recorded, {} replayed)",
                d.entity,
                d.series,
                w.sim_time_ns as f64 * 1e-9,
                w.a,
                w.b
            ),
            None => format!(
                "{}: {}: {} rows recorded, {} replayed",
                d.entity, d.series, d.len_a, d.len_b
            ),
        })
        .chain(
            check
                .missing_in_a
                .iter()
                .chain(&check.missing_in_b)
                .cloned(),
        )
        .collect()
}

/// The human account of a replay.
fn print_outcome(
    report: &ReplayReport,
    r: &Replayed,
    t: &viewer::rrd::Trace,
    exact: bool,
    rrd: &std::path::Path,
    out: &std::path::Path,
    profile: bool,
) {
    println!(
        "replayed {} plant ticks, {} actuator and {} controller steps of {} -> {}",
        r.trace.plant.len(),
        r.trace.actuator.len(),
        r.trace.command.len(),
        report.recording,
        out.join("trace.rrd").display()
    );
    if !r.complete {
        println!(
            "the recording ends early (interrupted run): replayed up to plant tick {}, the last complete tick; {} recorded steps after it not replayed",
            r.last_tick.map_or("-".into(), |t| t.to_string()),
            r.not_replayed
        );
    } else if !t.finished {
        println!(
            "the recording has no footer (its logger stopped mid-write: an interrupted run): every plant tick replayed; rows without their bus bookkeeping are not"
        );
    }
    if exact && !report.equals_recording {
        println!(
            "the replay DIFFERS from the recording ({} series; `rig inspect {} --diff {}` shows them):",
            report.differences.len(),
            rrd.display(),
            out.join("trace.rrd").display()
        );
        for d in report.differences.iter().take(5) {
            println!("  {d}");
        }
    } else if r.not_exact.is_empty() {
        println!(
            "bit-exact: every recorded signal replayed equal (checked as `rig inspect {} --diff {}`)",
            rrd.display(),
            out.join("trace.rrd").display()
        );
    } else {
        for w in &r.not_exact {
            println!("NOT bit-exact: {w}");
        }
    }
    for l in crate::links::describe(&report.links) {
        println!("  {l}");
    }
    if profile {
        println!("link profile: {}", out.join("links-profile.toml").display());
    }
}

/// The recorded scenario's signal assessments and baseline, judged on the
/// replay's trace (`OUT/assess.json`) by the run's own output step: a
/// what-if replay is judged by the same requirements as the run. Timing is
/// not judged (a replay runs in one thread).
fn assess_replay(
    spec: &RunSpec,
    replayed: &RunTrace,
    out: &std::path::Path,
    quiet: bool,
) -> anyhow::Result<()> {
    if spec.source == "built-in" {
        return Ok(());
    }
    // The scenario file as it is now (it may have moved: then nothing to judge).
    let Ok((_, Some((expect, test)))) = crate::expect::resolve_tables(&spec.source, None, &[])
    else {
        return Ok(());
    };
    let mut asked = expect.asked(&test);
    asked.timing = None;
    let replay = Finished {
        dir: out,
        spec,
        summary: None,
        trace: Some(replayed),
        asked: Some(asked),
        mode: None,
    };
    write_outputs(&replay, &[Output::Assessments { print: !quiet }])
}
