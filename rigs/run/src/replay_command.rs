//! `rig replay`: check the recording, re-execute it a window of the file
//! at a time while writing the replayed trace, check it against the
//! recording, report (replay.json), judge it by the scenario's
//! requirements, answer a what-if. Every step reads the files in windows
//! ([`viewer::rrd::scan_windows`], [`viewer::diff_files`],
//! [`crate::read_back`]): an hour's run replays in a few hundred MB, what
//! grows with it being the link ages' exact quantiles (~40 bytes a tick).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use crate::error::bad as bad_input;
use crate::links::{LinkAges, LinkInputs};
use crate::pipeline::{write_outputs, Finished, Output};
use crate::replay::{load_recording, replay_spec, ReplayEnd, Replayer};
use crate::spec::RunSpec;
use crate::summary::{Outcome, Summary};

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

/// A recording checked before anything runs: a run that ran to its end
/// left a finished file with every plant row its summary counts.
struct Recording {
    spec: RunSpec,
    /// The spec is the recorded one (no `--set`).
    exact: bool,
    /// The file was finished by its writer (footer or finish mark).
    finished: bool,
    /// The run was interrupted: it replays up to its last complete tick.
    interrupted: bool,
    /// The recorded ECU was external (whatever `--set` replaces it by): its
    /// link ages are taken at its steps' actual times.
    external_ecu: bool,
    /// The recorded plant's last `sim_time` [s] (the replay's file gets
    /// Rerun's footer as the run's did, [`viewer::trace::footer_for`]).
    plant_last_s: f64,
}

/// `rig replay`.
pub fn cmd(a: ReplayRequest) -> anyhow::Result<std::process::ExitCode> {
    let dir = &a.run_dir;
    let rec = load_checked(dir, &a.sets)?;
    let spec = &rec.spec;
    let exact = rec.exact;
    let rrd = dir.join("trace.rrd");
    let out = a.out.clone().unwrap_or_else(|| dir.join("replay"));
    std::fs::create_dir_all(&out)
        .map_err(|e| bad_input(format!("--out {}: cannot create: {e}", out.display())))?;
    let written = out.join("trace.rrd");
    // Written beside, and in place only once whole: an earlier replay's
    // trace is not lost to one that fails.
    let partial = out.join("trace.rrd.partial");
    let name = viewer::trace::recording_name(
        &spec.scenario,
        &spec.controller,
        if exact { "replay" } else { "replay (what-if)" },
        &crate::ui::timestamp(),
    );
    let target = Target {
        path: &partial,
        id: format!("replay-{}-{}", spec.scenario, spec.controller),
        name,
        footer: viewer::trace::footer_for(rec.plant_last_s),
        figure_copies: spec.trace.figure_copies,
    };
    let controller_period = spec
        .controller_params
        .period_ticks(spec.params.sim.tick_s)
        .map_err(bad_input)?;
    let links = || LinkInputs::new(controller_period, rec.external_ecu);
    let replayed = replay_file(&rrd, spec, exact, &target, &links);
    let (end, links) = match replayed {
        Ok(r) => r,
        Err(e) => {
            _ = std::fs::remove_file(&partial);
            return Err(e);
        }
    };
    // An interrupted run (outcome, or a file without its footer: the logger
    // was stopped) replays up to its last complete tick; a finished run
    // whose steps cannot all be replayed has lost part of its record.
    if !end.complete && !rec.interrupted && rec.finished {
        _ = std::fs::remove_file(&partial);
        return Err(bad_input(format!(
            "{}: {} recorded steps need samples the recording does not hold: it is incomplete",
            rrd.display(),
            end.not_replayed
        )));
    }
    std::fs::rename(&partial, &written)?;
    let links = links.ages();
    // The replay checks itself as `rig inspect A --diff B` would: a bit-exact
    // replay that differs from its recording is a bug (or a bus that lost a
    // message the recording cannot show), never a silent success.
    let check = viewer::diff_files(&rrd, &written, 0.0, 0.0)?;
    let differing = differences(&check, end.complete && rec.finished);
    let report = report_of(dir, links, &end, differing);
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
        print_outcome(&report, &end, rec.finished, exact, &rrd, &out, a.profile);
    }
    assess_replay(spec, &out, a.quiet)?;
    // A what-if answers with metrics side by side and the scenario's [expect].
    if !exact {
        let (recorded_spec, _) = replay_spec(dir, &[])?;
        let before = crate::read_back::read(&rrd, &recorded_spec)?;
        let after = crate::read_back::read(&written, spec)?;
        let answer = crate::whatif::answer(&crate::whatif::WhatIf {
            run_dir: dir,
            out: &out,
            sets: &a.sets,
            spec,
            before: &before.analysis?,
            after: &after.analysis?,
            replayed_links: after.links?.unwrap_or_default(),
            replayed_samples: end.plant_steps as u64,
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

/// Where and how the replayed trace is written (as the logger writes a
/// recorded one).
struct Target<'a> {
    path: &'a Path,
    id: String,
    name: String,
    footer: bool,
    figure_copies: bool,
}

impl Target<'_> {
    fn open(&self) -> anyhow::Result<viewer::trace::TraceWriter> {
        Ok(viewer::trace::TraceWriter::with_options(
            self.path,
            &self.id,
            viewer::trace::TraceOptions {
                recording_name: Some(self.name.clone()),
                footer: self.footer,
                figure_copies: self.figure_copies,
                ..Default::default()
            },
        )?)
    }
}

/// The replay of the recording `rrd` of a run of `spec`, written to
/// `target` as it goes: read and replayed a window at a time, or whole
/// where the recording cannot be cut into windows (rows out of time order,
/// or messages out of send order across them: no rig writes such a file).
/// How it ended, and the recording's link ages' inputs.
fn replay_file(
    rrd: &Path,
    spec: &RunSpec,
    exact: bool,
    target: &Target,
    links: &dyn Fn() -> LinkInputs,
) -> anyhow::Result<(ReplayEnd, LinkInputs)> {
    let mut s = Stream::new(rrd, spec, exact, target.open()?, links());
    let scanned = viewer::rrd::scan_windows(
        rrd,
        &hil_core::signals::is_message_entity,
        crate::read_back::WINDOW_ROWS,
        &mut |w| s.window(w),
    )
    .map_err(|e| bad_input(format!("{}: not a readable .rrd: {e:#}", rrd.display())))?;
    if let Some(e) = s.failed.take() {
        return Err(e);
    }
    if !scanned.out_of_order && s.replayer.needs_whole().is_none() {
        return s.finish();
    }
    drop(s);
    let t = viewer::rrd::read_trace(rrd)
        .map_err(|e| bad_input(format!("{}: not a readable .rrd: {e:#}", rrd.display())))?;
    let mut s = Stream::new(rrd, spec, exact, target.open()?, links());
    s.window(&t);
    if let Some(e) = s.failed.take() {
        return Err(e);
    }
    s.finish()
}

/// The replay as the windows of the recording pass: each replayed, its
/// output written, its link stamps kept.
struct Stream<'a> {
    rrd: &'a Path,
    replayer: Replayer,
    writer: viewer::trace::TraceWriter,
    links: LinkInputs,
    /// The first error (the windows after it are skipped).
    failed: Option<anyhow::Error>,
}

impl<'a> Stream<'a> {
    fn new(
        rrd: &'a Path,
        spec: &RunSpec,
        exact: bool,
        writer: viewer::trace::TraceWriter,
        links: LinkInputs,
    ) -> Self {
        Stream {
            rrd,
            replayer: Replayer::new(spec, exact),
            writer,
            links,
            failed: None,
        }
    }

    fn window(&mut self, w: &viewer::rrd::Trace) {
        if self.failed.is_some() || self.replayer.needs_whole().is_some() {
            return;
        }
        if let Err(e) = self.replay(w) {
            self.failed = Some(e);
        }
    }

    fn replay(&mut self, w: &viewer::rrd::Trace) -> anyhow::Result<()> {
        let rrd = self.rrd.display();
        // Its errors name the file already (the window's path).
        let (rec, bookkept) =
            load_recording(w).map_err(|e| bad_input(crate::error::one_line_error(&e)))?;
        if !bookkept {
            return Err(no_consumption_map(self.rrd));
        }
        self.links.add(&rec);
        self.replayer
            .window(&rec)
            .map_err(|e| bad_input(format!("{rrd}: {e}")))?;
        for m in self.replayer.drain() {
            self.writer.message(&m)?;
        }
        Ok(())
    }

    fn finish(self) -> anyhow::Result<(ReplayEnd, LinkInputs)> {
        let rrd = self.rrd.display().to_string();
        let end = self
            .replayer
            .finish()
            .map_err(|e| bad_input(format!("{rrd}: {e}")))?;
        self.writer.finish()?;
        Ok((end, self.links))
    }
}

fn no_consumption_map(rrd: &Path) -> anyhow::Error {
    bad_input(format!(
        "{}: no consumption map (/bus/*): recorded before bus ABI 2, cannot replay",
        rrd.display()
    ))
}

/// `replay.json` of a replay that ended as `end`, of the recording of
/// `dir` whose link ages are `links`.
fn report_of(
    dir: &Path,
    links: BTreeMap<String, LinkAges>,
    end: &ReplayEnd,
    differing: Vec<String>,
) -> ReplayReport {
    let verified = differing.is_empty();
    ReplayReport {
        recording: dir.display().to_string(),
        bit_exact: end.not_exact.is_empty() && verified,
        not_exact: end.not_exact.clone(),
        equals_recording: verified,
        differences: differing,
        complete: end.complete,
        last_tick: end.last_tick,
        not_replayed_steps: end.not_replayed,
        steps: [
            ("plant", end.plant_steps),
            ("actuator", end.actuator_steps),
            ("controller", end.commands),
        ]
        .into_iter()
        .map(|(k, n)| (k.to_string(), n))
        .collect(),
        links,
    }
}

/// The run folder's spec (with `sets`) and what its recording is, refused
/// as bad input before anything runs when it cannot be replayed or is not
/// whole. One pass over the file that decodes nothing it keeps.
fn load_checked(dir: &Path, sets: &[String]) -> anyhow::Result<Recording> {
    use hil_core::signals;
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
    let scanned = viewer::rrd::scan_windows(&rrd, &|_| false, usize::MAX, &mut |_| {})
        .map_err(|e| bad_input(format!("{}: not a readable .rrd: {e:#}", rrd.display())))?;
    let t = &scanned.trace;
    if let Some(why) = &t.stopped_early {
        return Err(bad_input(format!(
            "{}: truncated or corrupt ({why}): cannot replay",
            rrd.display()
        )));
    }
    let entity = |e: &str| scanned.summary.entities.iter().find(|s| s.entity == e);
    let rows = |e: &str| entity(e).map_or(0, |s| s.samples);
    // The bookkeeping of every topic the recording has messages of.
    let bookkept = signals::bus_groups().iter().all(|bus| {
        let topic = bus.entity().trim_start_matches("/bus");
        entity(bus.entity()).is_some() || rows(topic) == 0
    });
    if !bookkept || entity(signals::PLANT_BUS.entity).is_none() {
        return Err(no_consumption_map(&rrd));
    }
    let plant = signals::PLANT
        .iter()
        .map(|g| rows(g.entity))
        .min()
        .unwrap_or(0);
    let plant_last_s = entity(signals::PLANT[0].entity)
        .and_then(|e| e.last_ns)
        .map_or(0.0, |ns| ns as f64 * 1e-9);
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
        if !t.finished || samples.is_some_and(|n| n != plant as u64) {
            return Err(bad_input(format!(
                "{}: truncated: {} plant rows{}, the run's summary.json says {} (completed)",
                rrd.display(),
                plant,
                if t.finished { "" } else { " and no footer" },
                samples.map_or("-".into(), |n| n.to_string())
            )));
        }
    }
    Ok(Recording {
        spec,
        exact,
        finished: t.finished,
        interrupted: outcome.is_some_and(|o| !ran_to_end(o)),
        external_ecu,
        plant_last_s,
    })
}

/// Where the replayed trace differs from the recorded one, one line per
/// series. `whole`: both are complete; otherwise (a file without its
/// footer) they are compared on the rows both hold, since its last
/// messages may lack their bus bookkeeping (cut between the two).
fn differences(check: &viewer::DiffReport, whole: bool) -> Vec<String> {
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
    r: &ReplayEnd,
    finished: bool,
    exact: bool,
    rrd: &std::path::Path,
    out: &std::path::Path,
    profile: bool,
) {
    println!(
        "replayed {} plant ticks, {} actuator and {} controller steps of {} -> {}",
        r.plant_steps,
        r.actuator_steps,
        r.commands,
        report.recording,
        out.join("trace.rrd").display()
    );
    if !r.complete {
        println!(
            "the recording ends early (interrupted run): replayed up to plant tick {}, the last complete tick; {} recorded steps after it not replayed",
            r.last_tick.map_or("-".into(), |t| t.to_string()),
            r.not_replayed
        );
    } else if !finished {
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
fn assess_replay(spec: &RunSpec, out: &Path, quiet: bool) -> anyhow::Result<()> {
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
        // The assessments read the replay's trace.rrd.
        trace: None,
        asked: Some(asked),
        mode: None,
    };
    write_outputs(&replay, &[Output::Assessments { print: !quiet }])
}
