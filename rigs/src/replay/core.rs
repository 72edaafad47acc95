//! The replay core: re-execute a recorded run deterministically, in one
//! thread, with the same tasks (plant, actuator, ECU) the processes ran.
//!
//! What a realtime run leaves undetermined is *which* producer sample each
//! step saw; the recording says it (the consumption map: `Consumed` fields in
//! `PlantState`, `ActuatorState`, `ClutchCommand`), and each step's own tick
//! and stamp are in its message header. Replay runs every recorded step in a
//! causal order (a step runs once every sample it consumed has been replayed)
//! and hands it exactly those samples, as its link delivered them: the
//! link's value faults (drops, offset, noise, freeze) are recomputed with the
//! same random draws, which depend on each message's own header only
//! ([`LinkValues`], [`draw_key`]); delay and jitter need nothing, the map
//! already says what arrived when. The
//! producers' outputs are the *replayed* ones, so a changed controller
//! parameter (`--set`) propagates through the loop (then it is no longer a
//! bit-exact replay, and says so).
//!
//! A process restarted by `--kill … --restart-after` starts a new epoch (its
//! `seq` starts again at 0): a fresh task and fresh input links, as the new
//! process had. Because a message's drop and noise draws are keyed by its
//! producer tick and seq, neither a restart nor a message the receiver never
//! saw changes what the others looked like: noise replays exactly too.

use std::collections::{HashMap, HashSet};
use std::ops::Range;

use actuator_model::task::ActuatorTask;
use controller_rt::task::ControllerTask;
use hil_core::link::{draw_key, Corruptible, Delivery, LinkFaults, LinkValues};
use hil_core::msg::{ActuatorState, ClutchCommand, Consumed, HasHeader, Header, Sensors};
use hil_core::schedule::{ActuatorIn, ControllerIn, PlantIn, Task};
use plant_rt::PlantTask;

use crate::inprocess::Seq;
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

/// A recording that cannot be replayed (bad input: exit 2).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BadRecording(pub String);

impl std::fmt::Display for BadRecording {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}
impl std::error::Error for BadRecording {}

fn bad(msg: impl std::fmt::Display) -> BadRecording {
    BadRecording(msg.to_string())
}

/// `v` in send order: by the sender's clock, then its count (an unstamped,
/// in-process recording is already in send order).
fn in_send_order<T: HasHeader + Copy>(v: &[T]) -> Vec<T> {
    let mut v = v.to_vec();
    if v.iter().all(|m| m.header().sent_ns > 0) {
        v.sort_by_key(|m| (m.header().sent_ns, m.header().seq));
    }
    v
}

/// The sender's lives: a new one starts where `seq` steps back (a restart).
/// Inside one life `seq` must count up by one: a gap is a lost sample.
fn epochs<T: HasHeader>(topic: &str, v: &[T]) -> Result<Vec<Range<usize>>, BadRecording> {
    let mut out = Vec::new();
    let mut start = 0;
    for i in 0..v.len() {
        let seq = v[i].header().seq;
        if i > start && seq <= v[i - 1].header().seq {
            out.push(start..i);
            start = i;
        }
        let expected = (i - start) as u32;
        if seq != expected {
            return Err(bad(format!(
                "{topic}: sample seq {seq} where {expected} was due: the recording lost samples (see summary.trace.topics), it cannot be replayed"
            )));
        }
    }
    if !v.is_empty() {
        out.push(start..v.len());
    }
    Ok(out)
}

/// One receiving link of a consumer life: the value transform and what the
/// receiver held at its previous step.
struct InLink<T: Corruptible> {
    values: LinkValues<T>,
    /// Consumed sample of the previous step: (producer index, delivered value).
    held: Option<(usize, T)>,
}

impl<T: Corruptible + HasHeader> InLink<T> {
    fn new(faults: &LinkFaults, tick_s: f64) -> Result<Self, BadRecording> {
        Ok(InLink {
            values: LinkValues::new(faults, tick_s).map_err(bad)?,
            held: None,
        })
    }

    /// The receiver steps at `tick` using producer sample `idx` (`None`: none
    /// yet). Returns the delivered value and whether it is new at this step.
    fn step(
        &mut self,
        link: &str,
        produced: &[T],
        idx: Option<usize>,
        tick: u64,
    ) -> Result<Option<(T, bool)>, BadRecording> {
        self.values.at_step(tick);
        let Some(idx) = idx else { return Ok(None) };
        if let Some((i, v)) = self.held {
            if i == idx {
                return Ok(Some((v, false)));
            }
            if idx < i {
                return Err(bad(format!(
                    "{link}: a step used producer sample #{idx} after #{i}: the consumption map is not in send order"
                )));
            }
        }
        // The link's draws for a message depend on the message alone
        // (`draw_key`), not on which messages the receiver saw before it.
        let m = produced[idx];
        let key = draw_key(m.header().tick, m.header().seq);
        let Some(v) = self.values.pass(key, m) else {
            return Err(bad(format!(
                "{link}: a step used producer sample #{idx}, which this link drops: [links.{link}] differs from the run's, or the recording is not of this run"
            )));
        };
        let v = self.values.deliver(v);
        self.held = Some((idx, v));
        Ok(Some((v, true)))
    }
}

fn delivery<T>(value: T, tick: u64) -> Delivery<T> {
    Delivery {
        value,
        send_tick: tick,
        arrival_tick: tick,
    }
}

/// Replay `rec` (a recording of a run of `spec`). `--set` changes are
/// already in `spec`; `exact_spec` says whether it is the recorded one.
pub fn replay(spec: &RunSpec, rec: &RunTrace, exact_spec: bool) -> Result<Replayed, BadRecording> {
    let tick_s = spec.params.sim.tick_s;
    let links = &spec.links;
    let mut not_exact = Vec::new();
    if !exact_spec {
        not_exact.push(
            "parameters changed with --set: this is a what-if, not a bit-exact replay".into(),
        );
    }
    let plant_rec = in_send_order(&rec.plant);
    let sensors_rec = in_send_order(&rec.sensors);
    let act_rec = in_send_order(&rec.actuator);
    let cmd_rec = in_send_order(&rec.commands);
    if plant_rec.is_empty() {
        return Err(bad("plant/state: no samples in the recording"));
    }
    let plant_lives = epochs("plant/state", &plant_rec)?;
    if plant_lives.len() > 1 {
        return Err(bad("plant/state: the plant restarted; only the actuator and the controller can be replayed across a restart"));
    }
    epochs("plant/sensors", &sensors_rec)?;
    if sensors_rec.len() < plant_rec.len() {
        return Err(bad(format!(
            "plant/sensors: {} samples for {} plant ticks: the recording lost sensor samples",
            sensors_rec.len(),
            plant_rec.len()
        )));
    }
    // An external process is opaque: its recorded outputs are fed back as
    // they were (nothing of it re-executes); the others re-execute on them.
    let ctl_opaque = spec.has_external_controller();
    let act_opaque = spec.external.iter().any(|e| e.role == "actuator");
    let act_lives = if act_opaque {
        Vec::new()
    } else {
        epochs("actuator/state", &act_rec)?
    };
    let cmd_lives = if ctl_opaque {
        Vec::new()
    } else {
        epochs("controller/command", &cmd_rec)?
    };
    let replaces_external = !ctl_opaque && spec.external.iter().any(|e| e.role == "controller");
    if replaces_external {
        not_exact.push(format!(
            "the recorded external controller is replaced by {}: what it would have done on the same sensor samples at the same times",
            spec.controller
        ));
    }
    if (!rec.controller.is_empty() || replaces_external)
        && cmd_rec.iter().all(|c| c.sensors_used.valid == 0)
    {
        return Err(bad("controller/command: no command names the sensor sample it used (sensors_used, docs/bus.md): which sample each step saw is unknown, so no controller can be replayed on this schedule"));
    }
    // Recorded ECU internals, by their step (command and state share the header).
    let ctl_steps: HashSet<(u64, u64)> = rec
        .controller
        .iter()
        .map(|c| (c.header.tick, c.header.sent_ns))
        .collect();
    let ctl_overrun: HashMap<(u64, u64), u32> = rec
        .controller
        .iter()
        .map(|c| ((c.header.tick, c.header.sent_ns), c.overrun))
        .collect();
    for (name, faults) in [
        ("sensors_controller", &links.sensors_controller),
        ("actuator_plant", &links.actuator_plant),
        ("controller_plant", &links.controller_plant),
    ] {
        if faults.stuck_from_s.is_some() && plant_rec.iter().any(|p| p.header.sent_ns > 0) {
            not_exact.push(format!(
                "[links.{name}] stuck_from_s: the receiver's wall tick is not recorded, the freeze is replayed at its step tick"
            ));
        }
    }

    let session = plant_rec[0].header.session_id;
    let mut out = RunTrace::default();
    let mut sensors_at: HashMap<(u32, u64), usize> = HashMap::new();
    let mut act_at: HashMap<(u32, u64), usize> = HashMap::new();
    let mut cmd_at: HashMap<(u32, u64), usize> = HashMap::new();
    let find = |m: &HashMap<(u32, u64), usize>, c: &Consumed| -> Result<Option<usize>, ()> {
        match c.key() {
            None => Ok(None),
            Some(k) => m.get(&k).copied().map(Some).ok_or(()),
        }
    };
    if ctl_opaque {
        opaque(
            "controller/command",
            &cmd_rec,
            &mut cmd_at,
            &mut out.commands,
        )?;
        out.controller = rec.controller.clone();
    }
    if act_opaque {
        opaque("actuator/state", &act_rec, &mut act_at, &mut out.actuator)?;
    }

    // The plant.
    let mut plant =
        PlantTask::new(&spec.params, &spec.drive, session).map_err(|e| bad(e.to_string()))?;
    let mut plant_seq = (Seq::default(), Seq::default());
    let mut plant_act = InLink::<ActuatorState>::new(&links.actuator_plant, tick_s)?;
    let mut plant_cmd = InLink::<ClutchCommand>::new(&links.controller_plant, tick_s)?;
    let (mut sampled, mut stepped) = (0usize, 0usize);

    // The actuator: one task per life.
    let new_actuator =
        || ActuatorTask::new(&spec.actuator, spec.params.clutch.nominal_clamp_force_n).map_err(bad);
    let mut act_life = 0usize;
    let mut act_next = 0usize;
    let mut actuator = new_actuator()?;
    let mut act_seq = Seq::default();
    let mut act_cmd = InLink::<ClutchCommand>::new(&links.controller_actuator, tick_s)?;

    // The ECU: one task per life.
    let new_controller = || {
        ControllerTask::new(
            spec.kind(),
            &spec.controller_params,
            &spec.params,
            spec.drive.gear,
        )
        .map_err(bad)
    };
    let mut ctl_life = 0usize;
    let mut ctl_next = 0usize;
    let mut controller = if ctl_opaque {
        None
    } else {
        Some(new_controller()?)
    };
    let mut ctl_seq = (Seq::default(), Seq::default());
    let mut ctl_sensors = InLink::<Sensors>::new(&links.sensors_controller, tick_s)?;

    loop {
        let mut progress = false;
        // Plant: sample tick p (before its inputs), then step it.
        if sampled == stepped && sampled < plant_rec.len() {
            let k = plant.tick();
            let s = plant.sample(k, sensors_rec[sampled].header.sent_ns);
            let s = plant_seq.0.number(s);
            sensors_at.insert((s.header.seq, s.header.tick), out.sensors.len());
            out.sensors.push(s);
            sampled += 1;
            progress = true;
        }
        if stepped < sampled {
            let r = &plant_rec[stepped];
            if let (Ok(a), Ok(c)) = (
                find(&act_at, &r.actuator_used),
                find(&cmd_at, &r.command_used),
            ) {
                let k = plant.tick();
                let a = plant_act.step("actuator_plant", &out.actuator, a, k)?;
                let c = plant_cmd.step("controller_plant", &out.commands, c, k)?;
                let inputs = PlantIn {
                    actuator: a.filter(|(_, new)| *new).map(|(v, _)| delivery(v, k)),
                    command: c.filter(|(_, new)| *new).map(|(v, _)| delivery(v, k)),
                };
                let mut state = plant.step(k, &inputs, r.header.sent_ns).state;
                state.overrun = r.overrun;
                out.plant.push(plant_seq.1.number(state));
                stepped += 1;
                progress = true;
            }
        }
        // Actuator steps whose inputs exist.
        while act_life < act_lives.len() {
            let life = &act_lives[act_life];
            if act_next == life.end {
                act_life += 1;
                if act_life < act_lives.len() {
                    actuator = new_actuator()?;
                    act_seq = Seq::default();
                    act_next = act_lives[act_life].start;
                    act_cmd = InLink::new(&links.controller_actuator, tick_s)?;
                }
                continue;
            }
            let r = &act_rec[act_next];
            let (Ok(c), Ok(s)) = (
                find(&cmd_at, &r.command_used),
                find(&sensors_at, &r.sensors_used),
            ) else {
                break;
            };
            let k = r.header.tick;
            let c = act_cmd.step("controller_actuator", &out.commands, c, k)?;
            let inputs = ActuatorIn {
                command: c.filter(|(_, new)| *new).map(|(v, _)| delivery(v, k)),
                sensors: s.map_or(
                    Header {
                        session_id: session,
                        ..Default::default()
                    },
                    |i| out.sensors[i].header,
                ),
                sensors_seen: s.is_some(),
            };
            let mut state = actuator.step(k, &inputs, r.header.sent_ns);
            state.overrun = r.overrun;
            let state = act_seq.number(state);
            act_at.insert((state.header.seq, state.header.tick), out.actuator.len());
            out.actuator.push(state);
            act_next += 1;
            progress = true;
        }
        // ECU steps whose inputs exist.
        while ctl_life < cmd_lives.len() {
            let life = &cmd_lives[ctl_life];
            if ctl_next == life.end {
                ctl_life += 1;
                if ctl_life < cmd_lives.len() {
                    controller = Some(new_controller()?);
                    ctl_seq = (Seq::default(), Seq::default());
                    ctl_next = cmd_lives[ctl_life].start;
                    ctl_sensors = InLink::new(&links.sensors_controller, tick_s)?;
                }
                continue;
            }
            let r = &cmd_rec[ctl_next];
            let Ok(s) = find(&sensors_at, &r.sensors_used) else {
                break;
            };
            let k = r.header.tick;
            let s = ctl_sensors.step("sensors_controller", &out.sensors, s, k)?;
            let inputs = ControllerIn {
                sensors: s.map(|(v, _)| delivery(v, k)),
                now: r.header,
            };
            let Some(controller) = controller.as_mut() else {
                break;
            };
            let step = controller.step(k, &inputs, r.header.sent_ns);
            let command = ctl_seq.0.number(step.command);
            cmd_at.insert(
                (command.header.seq, command.header.tick),
                out.commands.len(),
            );
            out.commands.push(command);
            let key = (r.header.tick, r.header.sent_ns);
            // A built-in ECU in an external one's place records all its
            // internals (the external one may have sent none).
            if let Some(mut state) = step
                .state
                .filter(|_| replaces_external || ctl_steps.contains(&key))
            {
                state.overrun = ctl_overrun.get(&key).copied().unwrap_or(0);
                out.controller.push(ctl_seq.1.number(state));
            }
            ctl_next += 1;
            progress = true;
        }
        if !progress {
            break;
        }
    }
    let act_total = if act_opaque {
        act_rec.len()
    } else {
        act_lives.iter().map(|l| l.len()).sum::<usize>()
    };
    let not_replayed = (plant_rec.len() - stepped) + act_total - out.actuator.len()
        + (cmd_rec.len() - out.commands.len());
    Ok(Replayed {
        last_tick: out.plant.last().map(|p| p.header.tick),
        complete: not_replayed == 0,
        not_replayed,
        trace: out,
        not_exact,
    })
}

/// The recorded outputs of an external process, fed back unchanged (an
/// opaque task). Each must be named uniquely by its header's (seq, tick),
/// which is how its consumers' map names it.
fn opaque<T: HasHeader + Copy>(
    topic: &str,
    rec: &[T],
    at: &mut HashMap<(u32, u64), usize>,
    out: &mut Vec<T>,
) -> Result<(), BadRecording> {
    for m in rec {
        let key = (m.header().seq, m.header().tick);
        if at.insert(key, out.len()).is_some() {
            return Err(bad(format!(
                "{topic}: two messages of the external process carry seq {} and tick {}: header.seq must be its own count of messages on the topic (docs/bus.md), else the consumption map cannot tell them apart; the run cannot be replayed",
                key.0, key.1
            )));
        }
        out.push(*m);
    }
    Ok(())
}
