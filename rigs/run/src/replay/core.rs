//! The replay core: re-execute a recorded run deterministically, in one
//! thread, with the same tasks (plant, actuator, ECU) and inbound links the
//! processes ran: the `System`'s, one per task and life.
//!
//! What a realtime run leaves undetermined is *which* producer sample each
//! step saw; the recording says it (the consumption map: `Consumed` fields in
//! `PlantState`, `ActuatorState`, `ClutchCommand`), and each step's own tick
//! and stamp are in its message header. Replay runs every recorded step in a
//! causal order (a step runs once every sample it consumed has been replayed)
//! and hands it exactly those samples, as its link delivered them: each
//! goes through the run's link without its timing
//! ([`hil_core::link::LinkFaults::untimed`]), so its value faults (drops,
//! offset, noise, freeze) are recomputed with the same random draws, which
//! depend on each message's own header only ([`hil_core::link::draw_key`]);
//! delay and jitter need nothing, the map already says what arrived when.
//! One loop does this for every task ([`super::task_replay`]); what differs
//! per task is written once per slot ([`super::tasks`]). The
//! producers' outputs are the *replayed* ones, so a changed controller
//! parameter (`--set`) propagates through the loop (then it is no longer a
//! bit-exact replay, and says so).
//!
//! The recording comes a window of the file at a time ([`Replayer`]): a
//! step whose samples are not replayed yet waits for the next window, and
//! only the samples a step may still use are held, so what the replay
//! holds does not grow with the run.
//!
//! A process restarted by `--kill … --restart-after` starts a new epoch (its
//! `seq` starts again at 0): a fresh task and fresh input links, as the new
//! process had. Because a message's drop and noise draws are keyed by its
//! producer tick and seq, neither a restart nor a message the receiver never
//! saw changes what the others looked like: noise replays exactly too.

use hil_core::system::Message;
use hil_core::topology::{TaskId, Topic};

use super::error::{bad, BadRecording, Halt};
use super::published::{Published, KEPT};
use super::recorded::in_send_order;
use super::task_replay::{feed_back, replaying, Replaying, Run};
use super::tasks::{ActuatorReplay, CommandsNamed, ControllerReplay, PlantReplay};
use crate::spec::RunSpec;
use crate::trace::RunTrace;

/// What a replay produced and what the user must know about it.
#[derive(Debug, Clone, Default)]
pub struct Replayed {
    pub trace: RunTrace,
    /// Every recorded step was replayed.
    pub complete: bool,
    /// Last plant tick replayed.
    pub last_tick: Option<u64>,
    /// Steps recorded but not replayable (their inputs are not in the
    /// recording: an interrupted run's last, incomplete ticks).
    pub not_replayed: usize,
    /// Reasons the replay is not guaranteed bit-exact (empty: it is).
    pub not_exact: Vec<String>,
}

/// Replay `rec` (a recording of a run of `spec`), held whole. `--set`
/// changes are already in `spec`; `exact_spec` says whether it is the
/// recorded one.
pub fn replay(spec: &RunSpec, rec: &RunTrace, exact_spec: bool) -> Result<Replayed, BadRecording> {
    let mut r = Replayer::new(spec, exact_spec);
    let mut trace = RunTrace::default();
    r.window(rec)?;
    r.drain().into_iter().for_each(|m| trace.push(m));
    if let Some(why) = r.needs_whole() {
        // One window is the whole recording: nothing held was dropped.
        return Err(bad(why));
    }
    let end = r.finish()?;
    Ok(Replayed {
        trace,
        complete: end.complete,
        last_tick: end.last_tick,
        not_replayed: end.not_replayed,
        not_exact: end.not_exact,
    })
}

/// How a replay fed a window at a time ended.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ReplayEnd {
    /// Every recorded step was replayed.
    pub complete: bool,
    /// Last plant tick replayed.
    pub last_tick: Option<u64>,
    /// Steps recorded but not replayable (an interrupted run's last ticks).
    pub not_replayed: usize,
    /// Why the replay is not guaranteed bit-exact (empty: it is).
    pub not_exact: Vec<String>,
    /// Steps replayed: plant, actuator, controller commands.
    pub plant_steps: usize,
    pub actuator_steps: usize,
    pub commands: usize,
}

/// The replay of a recording given a window at a time, in send order
/// ([`crate::read_back`]'s windows of simulated time): each window's steps
/// run as soon as their inputs are replayed, and only the samples a step
/// may still use are held, so memory is bounded by the window, not the
/// run. What it publishes is [`Replayer::drain`]ed after each window.
pub struct Replayer {
    spec: RunSpec,
    /// Set on the first window (the session is the recording's).
    started: Option<Started>,
    out: Published,
    not_exact: Vec<String>,
    named: CommandsNamed,
    replaces_external: bool,
    /// Why this recording must be replayed whole instead.
    whole: Option<String>,
    end: ReplayEnd,
}

struct Started {
    run: Run,
    tasks: Vec<Box<dyn Replaying>>,
    /// Task slots replayed as recorded (external processes).
    opaque: Vec<TaskId>,
}

impl Replayer {
    pub fn new(spec: &RunSpec, exact_spec: bool) -> Self {
        let mut not_exact = Vec::new();
        if !exact_spec {
            not_exact.push(
                "parameters changed with --set: this is a what-if, not a bit-exact replay".into(),
            );
        }
        Replayer {
            spec: spec.clone(),
            started: None,
            out: Published::default(),
            not_exact,
            named: CommandsNamed::default(),
            replaces_external: ControllerReplay::replaces_external(spec),
            whole: None,
            end: ReplayEnd::default(),
        }
    }

    /// The tasks, once the first window names the session.
    fn start(&mut self, rec: &RunTrace) -> Result<Started, BadRecording> {
        let Some(first) = in_send_order(&rec.plant, |p| &p.header).first().copied() else {
            return Err(bad("plant/state: no samples in the recording"));
        };
        // Replay reads the links' receivers, topics and faults, not their lags.
        let topology = self
            .spec
            .topology(self.spec.params.sim.tick_s)
            .map_err(bad)?;
        let mut untimed = self.spec.clone();
        untimed.links = self.spec.links.untimed();
        let run = Run {
            spec: untimed,
            session: first.header.session_id,
            topology,
        };
        let controller = ControllerReplay::new(&self.spec, &mut self.not_exact);
        let slots: [(TaskId, Option<Box<dyn Replaying>>); 3] = [
            (TaskId::Plant, replaying(PlantReplay, &run)?),
            (TaskId::Actuator, replaying(ActuatorReplay, &run)?),
            (TaskId::Controller, replaying(controller, &run)?),
        ];
        let mut tasks = Vec::new();
        let mut opaque = Vec::new();
        // An external process is opaque: its recorded outputs are fed back
        // as they were, nothing of it re-executes.
        for (task, slot) in slots {
            match slot {
                Some(t) => tasks.push(t),
                None => opaque.push(task),
            }
        }
        Ok(Started { run, tasks, opaque })
    }

    /// Replays the next window of the recording (its messages of every
    /// topic after the previous window's). A recording that cannot be
    /// replayed a window at a time stops taking windows: see
    /// [`Replayer::needs_whole`].
    pub fn window(&mut self, rec: &RunTrace) -> Result<(), BadRecording> {
        if self.whole.is_some() {
            return Ok(());
        }
        match self.replay_window(rec) {
            Ok(()) => Ok(()),
            // Steps replayed on samples no command named fail for that reason.
            Err(Halt::Bad(e)) => self.named.check(self.replaces_external).and(Err(e)),
            Err(Halt::Whole(why)) => {
                self.whole = Some(why);
                Ok(())
            }
        }
    }

    fn replay_window(&mut self, rec: &RunTrace) -> Result<(), Halt> {
        self.named.window(rec);
        if self.started.is_none() {
            self.started = Some(self.start(rec)?);
        }
        let s = self.started.as_mut().expect("started above");
        for &task in &s.opaque {
            feed_back(task, &s.run, rec, &mut self.out)?;
        }
        for t in &mut s.tasks {
            t.window(&s.run, rec, &mut self.not_exact)?;
        }
        // Every step whose inputs exist, until none can run.
        loop {
            let mut progress = false;
            for t in &mut s.tasks {
                progress |= t.advance(&s.run, &mut self.out)?;
            }
            if !progress {
                break;
            }
        }
        for topic in Topic::ALL {
            let oldest = s.tasks.iter().filter_map(|t| t.holds(topic)).min();
            let read = s.run.topology.links.iter().any(|l| l.topic == topic);
            self.out.release(topic, oldest, if read { KEPT } else { 0 });
        }
        Ok(())
    }

    /// What the replay published since the last call, in order.
    pub fn drain(&mut self) -> Vec<Message> {
        let msgs = self.out.take_outbox();
        for m in &msgs {
            match m {
                Message::PlantState(p) => {
                    self.end.plant_steps += 1;
                    self.end.last_tick = Some(p.header.tick);
                }
                Message::ActuatorState(_) => self.end.actuator_steps += 1,
                Message::Command(_) => self.end.commands += 1,
                _ => {}
            }
        }
        msgs
    }

    /// Replayed samples held (for steps that may still use them).
    pub fn held(&self) -> usize {
        self.out.held()
    }

    /// The recording could not be replayed a window at a time (why): what
    /// was drained is not the replay; replay it whole ([`replay`]).
    pub fn needs_whole(&self) -> Option<&str> {
        self.whole.as_deref()
    }

    /// Once every window has been given (and drained): the checks of the
    /// whole recording, and how the replay ended.
    pub fn finish(mut self) -> Result<ReplayEnd, BadRecording> {
        let Some(s) = &self.started else {
            return Err(bad("plant/state: no samples in the recording"));
        };
        for t in &s.tasks {
            t.finish()?;
        }
        self.named.check(self.replaces_external)?;
        let not_replayed = s.tasks.iter().map(|t| t.left()).sum();
        self.end.not_replayed = not_replayed;
        self.end.complete = not_replayed == 0;
        self.end.not_exact = std::mem::take(&mut self.not_exact);
        Ok(self.end)
    }
}
