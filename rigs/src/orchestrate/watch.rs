//! Phase 2: the run — progress, timing reports, external processes, fault
//! injection (`--kill`, `--restart-after`), deaths and halts — until the
//! plant ends it; then the loops and the logger are stopped in order.

use std::collections::BTreeMap;
use std::os::unix::process::ExitStatusExt as _;
use std::path::Path;
use std::time::{Duration, Instant};

use hil_bus::process::ProcessStatus;
use hil_bus::services;
use hil_core::msg::{RigControl, TimingReport, Validate};
use iceoryx2::port::update_connections::UpdateConnections as _;
use indicatif::ProgressBar;

use super::procs::describe;
use super::{OnDeath, Rig, RunOptions, Watched, MODEL_FAILED, OVERRUN_HALT};
use crate::spec::RunSpec;
use crate::summary::{Fault, FaultKind, Outcome, Process};
use crate::ui::progress_bar;

/// Watches the run every 10 ms until the plant exits, a loop halts, a death
/// ends it (`--on-death halt`) or Ctrl-C.
pub(super) fn watch(
    rig: &mut Rig,
    spec: &RunSpec,
    dir: &Path,
    opts: &RunOptions,
) -> anyhow::Result<Watched> {
    let total_ticks = (spec.drive.duration_s / spec.params.sim.tick_s).round() as u64;
    let pb = if opts.quiet {
        ProgressBar::hidden()
    } else {
        progress_bar(
            total_ticks,
            &format!("{} {}", spec.scenario, rig.mode.name()),
        )
    };
    let mut faults: Vec<Fault> = Vec::new();
    let mut outcome = Outcome::Completed;
    // Faults of processes that exited 0 before the plant finished (index).
    let mut clean_exits: Vec<usize> = Vec::new();
    let mut sim_tick = 0u64;
    let mut killed_at: Option<Instant> = None;
    let mut plant_done_at: Option<Instant> = None;
    let mut interrupted = false;
    let fault = |t_s: f64, process: Process, kind: FaultKind, detail: String| Fault {
        t_s,
        process,
        kind,
        detail,
    };
    loop {
        std::thread::sleep(Duration::from_millis(10));
        let _ = rig.control_pub.update_connections();
        drain_progress(&rig.progress_sub, rig.session, &mut sim_tick);
        drain_reports(
            &rig.timing_sub,
            rig.session,
            &mut rig.reports,
            &mut rig.rejected_reports,
        );
        pb.set_position(sim_tick.min(total_ticks));
        let t_s = sim_tick as f64 * spec.params.sim.tick_s;
        pb.set_message(crate::ui::run_progress(t_s, spec.drive.duration_s));
        for (process, kind, detail) in rig.observer.poll() {
            faults.push(fault(t_s, process, kind, detail));
        }
        if hil_bus::shutdown::requested() {
            interrupted = true;
            outcome = Outcome::Interrupted;
            break;
        }
        // Fault injection: SIGKILL a process at a simulated time.
        if let Some(kill) = &opts.kill {
            if killed_at.is_none() && t_s >= kill.at_s {
                if let Some(p) = rig.procs.iter().find(|p| p.process == kill.process) {
                    p.signal(libc::SIGKILL);
                    killed_at = Some(Instant::now());
                    faults.push(fault(
                        t_s,
                        p.process,
                        FaultKind::Killed,
                        "SIGKILL injected by --kill".into(),
                    ));
                }
            }
            if let (Some(k), Some(after)) = (killed_at, opts.restart_after_s) {
                if let Some(p) = rig.procs.iter_mut().find(|p| p.process == kill.process) {
                    if !p.running() && p.exit.is_some() && k.elapsed().as_secs_f64() >= after {
                        p.start()?;
                        faults.push(fault(t_s, p.process, FaultKind::Restarted, String::new()));
                        killed_at = Some(Instant::now() + Duration::from_secs(1_000_000));
                    }
                }
            }
        }
        let mut plant_exit = None;
        for p in rig.procs.iter_mut() {
            let Some(st) = p.poll() else { continue };
            if p.process == Process::Plant {
                plant_exit = Some(st);
                continue;
            }
            if st.code() == Some(0)
                && plant_finished(&rig.progress_sub, rig.session, &mut sim_tick, total_ticks)
            {
                // Lockstep: the actuator and the controller exit 0 when
                // the plant signals the end after its last tick. That is
                // the end of the run, not a death.
                continue;
            }
            let injected = opts.kill.is_some_and(|k| k.process == p.process)
                && faults
                    .iter()
                    .any(|f| f.kind == FaultKind::Killed && f.process == p.process)
                && st.signal() == Some(9);
            if st.code() == Some(0) {
                clean_exits.push(faults.len());
            }
            faults.push(fault(t_s, p.process, FaultKind::Died, describe(&st)));
            if !injected && opts.on_death == OnDeath::Halt {
                outcome = Outcome::Failed;
            }
        }
        if let Some(st) = plant_exit {
            plant_done_at = Some(Instant::now());
            match st.code() {
                Some(0) => {}
                Some(OVERRUN_HALT) => {
                    outcome = Outcome::Halted;
                    faults.push(fault(
                        t_s,
                        Process::Plant,
                        FaultKind::OverrunHalt,
                        halt_detail(dir, Process::Plant),
                    ));
                }
                Some(MODEL_FAILED) => {
                    outcome = Outcome::Failed;
                    faults.push(fault(
                        t_s,
                        Process::Plant,
                        FaultKind::ModelFailed,
                        status_detail(dir, Process::Plant, "the plant's model could not step"),
                    ));
                }
                _ => {
                    outcome = Outcome::Failed;
                    faults.push(fault(t_s, Process::Plant, FaultKind::Died, describe(&st)));
                }
            }
            break;
        }
        if outcome != Outcome::Completed {
            break;
        }
        // An actuator or controller halting on overrun ends the run too.
        if let Some(p) = rig
            .procs
            .iter()
            .find(|p| p.exit.and_then(|e| e.code()) == Some(OVERRUN_HALT))
        {
            outcome = Outcome::Halted;
            faults.push(fault(
                t_s,
                p.process,
                FaultKind::OverrunHalt,
                halt_detail(dir, p.process),
            ));
            break;
        }
    }
    pb.finish_and_clear();
    if faults.iter().any(|f| f.kind == FaultKind::ModelFailed) {
        // The plant ended the run at its model's failure; in lockstep its
        // peers then end with it (exit 0): that is no death of theirs.
        let mut i = 0;
        faults.retain(|_| {
            i += 1;
            !clean_exits.contains(&(i - 1))
        });
    }
    Ok(Watched {
        outcome,
        faults,
        interrupted,
        sim_tick,
        loop_wall_s: plant_done_at.map(|t| (t - rig.wall0).as_secs_f64()),
    })
}

/// Stops the loops, collects their final timing reports, then stops the
/// logger (it drains what is left) and cleans the namespace.
pub(super) fn stop(rig: &mut Rig) {
    let stop = RigControl::new(rig.session, rig.start_mono_ns, true);
    // A lost stop is not fatal: `finish` ends what does not stop by itself
    // (SIGTERM, then SIGKILL). It is counted in `summary.rt.warnings`.
    if let Err(e) = rig.control_pub.send_copy(stop) {
        rig.control_failures
            .push(format!("rig/control: stop not sent: {e:?}"));
    }
    for p in rig
        .procs
        .iter_mut()
        .filter(|p| p.process != Process::Viewer)
    {
        p.finish(Duration::from_secs(3));
    }
    let t0 = Instant::now();
    let finals = |r: &BTreeMap<u32, TimingReport>| r.values().filter(|r| r.is_final == 1).count();
    while t0.elapsed() < Duration::from_millis(500) && finals(&rig.reports) < 3 {
        drain_reports(
            &rig.timing_sub,
            rig.session,
            &mut rig.reports,
            &mut rig.rejected_reports,
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    drain_reports(
        &rig.timing_sub,
        rig.session,
        &mut rig.reports,
        &mut rig.rejected_reports,
    );
    if let Err(e) = rig.control_pub.send_copy(stop) {
        rig.control_failures.push(format!(
            "rig/control: stop (for the logger) not sent: {e:?}"
        ));
    }
    if let Some(v) = rig.procs.iter_mut().find(|p| p.process == Process::Viewer) {
        v.finish(Duration::from_secs(15));
    }
    let _ = services::cleanup_stale(&rig.cfg);
}

/// Has the plant published its last tick? Drains the progress subscriber
/// first: the plant publishes the state of its last tick before it signals
/// the end, so a process that exited on that signal is seen after it.
pub(super) fn plant_finished(
    sub: &services::TopicSubscriber<hil_core::msg::PlantState>,
    session: u64,
    sim_tick: &mut u64,
    total_ticks: u64,
) -> bool {
    drain_progress(sub, session, sim_tick);
    *sim_tick + 1 >= total_ticks
}

/// The plant's newest tick, from its state messages of *this* session
/// (validated like every receive: another run's or a corrupt sample never
/// moves the progress or ends the run).
pub(super) fn drain_progress(
    sub: &services::TopicSubscriber<hil_core::msg::PlantState>,
    session: u64,
    sim_tick: &mut u64,
) {
    if let Ok(d) = services::drain_latest(sub, session) {
        if let Some(s) = d.latest {
            *sim_tick = s.header.tick;
        }
    }
}

pub(super) fn drain_reports(
    sub: &services::TopicSubscriber<TimingReport>,
    session: u64,
    out: &mut BTreeMap<u32, TimingReport>,
    rejected: &mut u64,
) {
    loop {
        let s = match sub.receive() {
            Ok(Some(s)) => s,
            Ok(None) => break,
            // A receive error is counted with the rejected reports.
            Err(_) => {
                *rejected += 1;
                break;
            }
        };
        let r = *s.payload();
        if r.validate(session).is_err() {
            *rejected += 1;
            continue;
        }
        // Keep the newest; a final report is never replaced by a periodic one.
        let keep_old = out
            .get(&r.process)
            .is_some_and(|old| old.is_final == 1 && r.is_final == 0);
        if !keep_old {
            out.insert(r.process, r);
        }
    }
}

/// The one-line reason a process gave for its halt (its status file).
fn halt_detail(dir: &Path, process: Process) -> String {
    status_detail(dir, process, "overrun policy halted the run")
}

/// The one line a process's status file gives for how it ended, or `otherwise`.
fn status_detail(dir: &Path, process: Process, otherwise: &str) -> String {
    match ProcessStatus::read(dir, process.name()) {
        Ok(Some(st)) if !st.detail.is_empty() => st.detail,
        Ok(_) => otherwise.into(),
        Err(e) => format!("{otherwise} (status unreadable: {e})"),
    }
}
