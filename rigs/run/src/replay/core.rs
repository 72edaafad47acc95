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
//! A process restarted by `--kill … --restart-after` starts a new epoch (its
//! `seq` starts again at 0): a fresh task and fresh input links, as the new
//! process had. Because a message's drop and noise draws are keyed by its
//! producer tick and seq, neither a restart nor a message the receiver never
//! saw changes what the others looked like: noise replays exactly too.

use super::error::{bad, BadRecording};
use super::published::Published;
use super::recorded::in_send_order;
use super::task_replay::{replaying, Replaying, Run};
use super::tasks::{ActuatorReplay, ControllerReplay, PlantReplay};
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

/// Replay `rec` (a recording of a run of `spec`). `--set` changes are
/// already in `spec`; `exact_spec` says whether it is the recorded one.
pub fn replay(spec: &RunSpec, rec: &RunTrace, exact_spec: bool) -> Result<Replayed, BadRecording> {
    let mut not_exact = Vec::new();
    if !exact_spec {
        not_exact.push(
            "parameters changed with --set: this is a what-if, not a bit-exact replay".into(),
        );
    }
    let Some(first) = in_send_order(&rec.plant, |p| &p.header).first().copied() else {
        return Err(bad("plant/state: no samples in the recording"));
    };
    let session = first.header.session_id;
    // Replay reads the links' receivers, topics and faults, not their lags.
    let topology = spec.topology(spec.params.sim.tick_s).map_err(bad)?;
    let mut untimed = spec.clone();
    untimed.links = spec.links.untimed();
    let run = Run {
        spec: &untimed,
        rec,
        session,
        topology,
    };
    let controller = ControllerReplay::new(spec, rec, &mut not_exact)?;
    let mut out = Published::default();
    // One per task slot; an external process is opaque (its recorded
    // outputs are fed back as they were, nothing of it re-executes).
    let mut tasks: Vec<Box<dyn Replaying>> = [
        replaying(PlantReplay, &run, &mut out, &mut not_exact)?,
        replaying(ActuatorReplay, &run, &mut out, &mut not_exact)?,
        replaying(controller, &run, &mut out, &mut not_exact)?,
    ]
    .into_iter()
    .flatten()
    .collect();
    // Every step whose inputs exist, until none can run.
    loop {
        let mut progress = false;
        for t in &mut tasks {
            progress |= t.advance(&mut out)?;
        }
        if !progress {
            break;
        }
    }
    let not_replayed = tasks.iter().map(|t| t.left()).sum();
    let trace = out.into_trace();
    Ok(Replayed {
        last_tick: trace.plant.last().map(|p| p.header.tick),
        complete: not_replayed == 0,
        not_replayed,
        trace,
        not_exact,
    })
}
