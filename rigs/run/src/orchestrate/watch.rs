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
    let mut w = Watch {
        faults: Vec::new(),
        outcome: Outcome::Completed,
        clean_exits: Vec::new(),
        sim_tick: 0,
        killed_at: None,
        plant_done_at: None,
        interrupted: false,
        total_ticks,
    };
    loop {
        std::thread::sleep(Duration::from_millis(10));
        let _ = rig.control_pub.update_connections();
        drain_progress(&rig.progress_sub, rig.session, &mut w.sim_tick);
        drain_reports(
            &rig.timing_sub,
            rig.session,
            &mut rig.reports,
            &mut rig.rejected_reports,
        );
        pb.set_position(w.sim_tick.min(total_ticks));
        let t_s = w.sim_tick as f64 * spec.params.sim.tick_s;
        pb.set_message(crate::ui::run_progress(t_s, spec.drive.duration_s));
        for (process, kind, detail) in rig.observer.poll() {
            w.fault(t_s, process, kind, detail);
        }
        if hil_bus::shutdown::requested() {
            w.interrupted = true;
            w.outcome = Outcome::Interrupted;
            break;
        }
        w.inject(rig, opts, t_s)?;
        if let Some(st) = w.poll_children(rig, opts, t_s) {
            w.plant_exited(st, dir, t_s);
            break;
        }
        if w.outcome != Outcome::Completed || w.loop_halted(rig, dir, t_s) {
            break;
        }
    }
    pb.finish_and_clear();
    Ok(w.finish(rig.wall0))
}

/// What [`watch`] has seen so far.
struct Watch {
    faults: Vec<Fault>,
    outcome: Outcome,
    /// Faults of processes that exited 0 before the plant finished (index).
    clean_exits: Vec<usize>,
    sim_tick: u64,
    killed_at: Option<Instant>,
    plant_done_at: Option<Instant>,
    interrupted: bool,
    total_ticks: u64,
}

impl Watch {
    fn fault(&mut self, t_s: f64, process: Process, kind: FaultKind, detail: String) {
        self.faults.push(Fault {
            t_s,
            process,
            kind,
            detail,
        });
    }

    /// Fault injection: SIGKILL a process at a simulated time, restart it
    /// `--restart-after` later.
    fn inject(&mut self, rig: &mut Rig, opts: &RunOptions, t_s: f64) -> anyhow::Result<()> {
        let Some(kill) = &opts.kill else {
            return Ok(());
        };
        if self.killed_at.is_none() && t_s >= kill.at_s {
            if let Some(p) = rig.procs.iter().find(|p| p.process == kill.process) {
                p.signal(libc::SIGKILL);
                self.killed_at = Some(Instant::now());
                let process = p.process;
                self.fault(
                    t_s,
                    process,
                    FaultKind::Killed,
                    "SIGKILL injected by --kill".into(),
                );
            }
        }
        if let (Some(k), Some(after)) = (self.killed_at, opts.restart_after_s) {
            if let Some(p) = rig.procs.iter_mut().find(|p| p.process == kill.process) {
                if !p.running() && p.exit.is_some() && k.elapsed().as_secs_f64() >= after {
                    p.start()?;
                    let process = p.process;
                    self.fault(t_s, process, FaultKind::Restarted, String::new());
                    self.killed_at = Some(Instant::now() + Duration::from_secs(1_000_000));
                }
            }
        }
        Ok(())
    }

    /// Every child that exited since the last poll: a death is a fault (and
    /// ends the run with `--on-death halt`); the plant's exit is returned.
    fn poll_children(
        &mut self,
        rig: &mut Rig,
        opts: &RunOptions,
        t_s: f64,
    ) -> Option<std::process::ExitStatus> {
        let mut plant_exit = None;
        for i in 0..rig.procs.len() {
            let Some(st) = rig.procs[i].poll() else {
                continue;
            };
            let process = rig.procs[i].process;
            if process == Process::Plant {
                plant_exit = Some(st);
                continue;
            }
            if st.code() == Some(0)
                && plant_finished(
                    &rig.progress_sub,
                    rig.session,
                    &mut self.sim_tick,
                    self.total_ticks,
                )
            {
                // Lockstep: the actuator and the controller exit 0 when
                // the plant signals the end after its last tick. That is
                // the end of the run, not a death.
                continue;
            }
            let injected = opts.kill.is_some_and(|k| k.process == process)
                && self
                    .faults
                    .iter()
                    .any(|f| f.kind == FaultKind::Killed && f.process == process)
                && st.signal() == Some(9);
            if st.code() == Some(0) {
                self.clean_exits.push(self.faults.len());
            }
            self.fault(t_s, process, FaultKind::Died, describe(&st));
            if !injected && opts.on_death == OnDeath::Halt {
                self.outcome = Outcome::Failed;
            }
        }
        plant_exit
    }

    /// The plant ended the run: how.
    fn plant_exited(&mut self, st: std::process::ExitStatus, dir: &Path, t_s: f64) {
        self.plant_done_at = Some(Instant::now());
        match st.code() {
            Some(0) => {}
            Some(OVERRUN_HALT) => {
                self.outcome = Outcome::Halted;
                self.fault(
                    t_s,
                    Process::Plant,
                    FaultKind::OverrunHalt,
                    halt_detail(dir, Process::Plant),
                );
            }
            Some(MODEL_FAILED) => {
                self.outcome = Outcome::Failed;
                self.fault(
                    t_s,
                    Process::Plant,
                    FaultKind::ModelFailed,
                    status_detail(dir, Process::Plant, "the plant's model could not step"),
                );
            }
            _ => {
                self.outcome = Outcome::Failed;
                self.fault(t_s, Process::Plant, FaultKind::Died, describe(&st));
            }
        }
    }

    /// An actuator or controller halting on overrun ends the run too.
    fn loop_halted(&mut self, rig: &Rig, dir: &Path, t_s: f64) -> bool {
        let Some(p) = rig
            .procs
            .iter()
            .find(|p| p.exit.and_then(|e| e.code()) == Some(OVERRUN_HALT))
        else {
            return false;
        };
        self.outcome = Outcome::Halted;
        self.fault(
            t_s,
            p.process,
            FaultKind::OverrunHalt,
            halt_detail(dir, p.process),
        );
        true
    }

    fn finish(mut self, wall0: Instant) -> Watched {
        if self.faults.iter().any(|f| f.kind == FaultKind::ModelFailed) {
            // The plant ended the run at its model's failure; in lockstep its
            // peers then end with it (exit 0): that is no death of theirs.
            let mut i = 0;
            let clean = &self.clean_exits;
            self.faults.retain(|_| {
                i += 1;
                !clean.contains(&(i - 1))
            });
        }
        Watched {
            outcome: self.outcome,
            faults: self.faults,
            interrupted: self.interrupted,
            sim_tick: self.sim_tick,
            loop_wall_s: self.plant_done_at.map(|t| (t - wall0).as_secs_f64()),
        }
    }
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
