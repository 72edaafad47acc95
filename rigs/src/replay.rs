//! `rig replay RUN_DIR`: re-execute a recorded run deterministically, in one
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

/// Write a replayed trace as the logger writes a recorded one.
pub fn write_trace(
    trace: &RunTrace,
    path: &std::path::Path,
    recording_id: &str,
    name: &str,
) -> anyhow::Result<u64> {
    use hil_core::msg::ProcessKind;
    let mut w = viewer::trace::TraceWriter::with_options(
        path,
        recording_id,
        viewer::trace::TraceOptions {
            recording_name: Some(name.to_string()),
            ..Default::default()
        },
    )?;
    for p in &trace.plant {
        w.plant_state(p)?;
        if p.overrun == 1 {
            w.mark_overrun(ProcessKind::Plant, p.header.tick, p.header.sim_time_ns)?;
        }
    }
    for s in &trace.sensors {
        w.sensors(s)?;
    }
    for a in &trace.actuator {
        w.actuator(a)?;
        if a.overrun == 1 {
            w.mark_overrun(ProcessKind::Actuator, a.header.tick, a.header.sim_time_ns)?;
        }
    }
    for c in &trace.commands {
        w.command(c)?;
    }
    for c in &trace.controller {
        w.controller(c)?;
        if c.overrun == 1 {
            w.mark_overrun(ProcessKind::Controller, c.header.tick, c.header.sim_time_ns)?;
        }
    }
    Ok(w.finish()?.plant)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec() -> RunSpec {
        RunSpec::resolve("tip-in", Some("gain-scheduled"), &[]).unwrap()
    }

    /// A realtime-like run in one thread: every message reaches each
    /// receiver 0–2 wall ticks late (drained then, as the realtime runner
    /// does), the plant skips cycles (its tick lags the wall clock), the ECU
    /// steps on whatever sensor sample it holds, the actuator on its own
    /// tick. What it recorded is all a replay gets.
    fn jittery_run(spec: &RunSpec, seed: u64) -> RunTrace {
        use hil_core::schedule::{ActuatorInbound, Arrival, ControllerInbound, PlantInbound};
        let mut x = seed | 1;
        let mut rnd = move |n: u64| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x % n
        };
        let tick_s = spec.params.sim.tick_s;
        let l = &spec.links;
        let mut plant = PlantTask::new(&spec.params, &spec.drive, 7).unwrap();
        let mut actuator =
            ActuatorTask::new(&spec.actuator, spec.params.clutch.nominal_clamp_force_n).unwrap();
        let mut controller = ControllerTask::new(
            spec.kind(),
            &spec.controller_params,
            &spec.params,
            spec.drive.gear,
        )
        .unwrap();
        let period = controller.period_ticks();
        let topo = hil_core::topology::Topology::standard(period);
        let mut p_in = PlantInbound::new(&topo, l, tick_s).unwrap();
        let mut a_in = ActuatorInbound::new(&topo, l, tick_s, 7).unwrap();
        let mut c_in = ControllerInbound::new(&topo, l, tick_s, 7).unwrap();
        let mut seq = crate::inprocess::Numbering::default();
        let mut out = RunTrace::default();
        // (visible from wall tick, message) per receiver.
        let (mut to_act_s, mut to_ctl_s) =
            (Vec::<(u64, Sensors)>::new(), Vec::<(u64, Sensors)>::new());
        let (mut to_act_c, mut to_plant_c) = (
            Vec::<(u64, ClutchCommand)>::new(),
            Vec::<(u64, ClutchCommand)>::new(),
        );
        let mut to_plant_a = Vec::<(u64, ActuatorState)>::new();
        // A bus keeps the send order: a message is never visible before an earlier one.
        fn put<T>(q: &mut Vec<(u64, T)>, at: u64, m: T) {
            let at = q.last().map_or(at, |(t, _)| at.max(*t));
            q.push((at, m));
        }
        fn due<T: Copy>(q: &mut Vec<(u64, T)>, k: u64) -> Vec<T> {
            let (now, later): (Vec<_>, Vec<_>) = q.iter().partition(|(t, _)| *t <= k);
            *q = later;
            now.into_iter().map(|(_, m)| m).collect()
        }
        let stamp = |k: u64, phase: u64| 1_000_000_000 + k * 1_000_000 + phase;
        let mut k = 0u64;
        while !plant.done() {
            let wall = Arrival::Drained { wall_tick: k };
            let plant_runs = rnd(50) != 0;
            let sample = plant_runs.then(|| {
                let s = seq.sensors.number(plant.sample(plant.tick(), stamp(k, 10)));
                out.sensors.push(s);
                put(&mut to_act_s, k + rnd(2), s);
                put(&mut to_ctl_s, k + rnd(3), s);
                s
            });
            if k.is_multiple_of(period) {
                for s in due(&mut to_ctl_s, k) {
                    c_in.accept(wall, s);
                }
                let inputs = c_in.inputs(k);
                let tick = inputs.sensors.map_or(k, |d| d.value.header.tick);
                let o = controller.step(tick, &inputs, stamp(k, 300));
                let c = seq.command.number(o.command);
                out.commands.push(c);
                out.controller
                    .extend(o.state.map(|s| seq.controller.number(s)));
                put(&mut to_act_c, k + 1 + rnd(3), c);
                put(&mut to_plant_c, k + 1 + rnd(2), c);
            }
            for s in due(&mut to_act_s, k) {
                a_in.see_sensors(s.header);
            }
            for c in due(&mut to_act_c, k) {
                a_in.command.accept(wall, c);
            }
            let a = seq
                .actuator
                .number(actuator.step(k, &a_in.inputs(k), stamp(k, 600)));
            out.actuator.push(a);
            put(&mut to_plant_a, k + 1 + rnd(2), a);
            if let Some(s) = sample {
                for a in due(&mut to_plant_a, k) {
                    p_in.actuator.accept(wall, a);
                }
                for c in due(&mut to_plant_c, k) {
                    p_in.command.accept(wall, c);
                }
                let st = plant
                    .step(s.header.tick, &p_in.inputs(k), stamp(k, 20))
                    .state;
                out.plant.push(seq.plant.number(st));
            }
            k += 1;
        }
        out
    }

    fn assert_same(a: &RunTrace, b: &RunTrace) {
        assert_eq!(a.plant.len(), b.plant.len());
        for (x, y) in a.plant.iter().zip(&b.plant) {
            assert_eq!(x, y, "plant tick {}", x.header.tick);
        }
        assert_eq!(a.sensors, b.sensors);
        assert_eq!(a.actuator, b.actuator);
        assert_eq!(a.commands, b.commands);
        assert_eq!(a.controller, b.controller);
    }

    #[test]
    fn a_jittery_run_with_link_faults_replays_bit_for_bit() {
        let mut spec = spec();
        spec.drive.duration_s = 3.0;
        let f = |delay, jitter, drop, noise| LinkFaults {
            delay_ms: Some(delay),
            jitter_ms: Some(jitter),
            drop_prob: Some(drop),
            noise_std: Some(noise),
            seed: Some(3),
            ..Default::default()
        };
        spec.links.sensors_controller = f(1.0, 3.0, 0.05, 0.2);
        spec.links.controller_actuator = f(2.0, 5.0, 0.1, 50.0);
        spec.links.actuator_plant = f(0.0, 2.0, 0.02, 10.0);
        for seed in [1, 2, 3] {
            let rec = jittery_run(&spec, seed);
            let r = replay(&spec, &rec, true).unwrap();
            assert!(r.complete && r.not_exact.is_empty(), "{:?}", r.not_exact);
            assert_same(&r.trace, &rec);
            // The faults really changed the run.
            assert_ne!(rec.plant, crate::inprocess::run(&spec, 7).unwrap().plant);
        }
    }

    #[test]
    fn a_changed_parameter_is_a_what_if_and_says_so() {
        let spec = spec();
        let rec = jittery_run(&spec, 5);
        let mut other = spec.clone();
        other.controller_params = RunSpec::resolve(
            "tip-in",
            Some("gain-scheduled"),
            &["controller.gain=300".into()],
        )
        .unwrap()
        .0
        .controller_params;
        let r = replay(&other, &rec, false).unwrap();
        assert!(r.complete);
        assert!(r.not_exact[0].contains("--set"));
        assert_ne!(r.trace.commands, rec.commands, "the new gain acted");
    }

    /// `spec` as a run with an external ECU (what `rig run --external controller` records).
    fn as_external(spec: &RunSpec) -> RunSpec {
        let mut ext = spec.clone();
        ext.controller = crate::spec::EXTERNAL_CONTROLLER.into();
        ext.external = vec![crate::spec::ExternalSpec {
            role: "controller".into(),
            abi_version: hil_core::msg::ABI_VERSION,
            period_ns: 10_000_000,
            connect_timeout_s: 30.0,
        }];
        ext
    }

    #[test]
    fn an_external_controller_replays_as_recorded_and_can_be_replaced() {
        let spec = spec();
        let rec = jittery_run(&spec, 4);
        let ext = as_external(&spec);
        // Opaque: its recorded commands are fed back, plant and actuator re-execute.
        let r = replay(&ext, &rec, true).unwrap();
        assert!(r.complete && r.not_exact.is_empty(), "{:?}", r.not_exact);
        assert_same(&r.trace, &rec);
        // Without its internals (an ECU that publishes commands only) too.
        let mut bare = rec.clone();
        bare.controller.clear();
        let r = replay(&ext, &bare, true).unwrap();
        assert!(r.complete);
        assert_eq!(r.trace.plant, rec.plant);
        // What it sent is what acts: other commands, another run.
        let mut other = rec.clone();
        for c in other.commands.iter_mut().filter(|c| c.header.tick > 6100) {
            c.clamp_force_cmd_n = 1500.0;
        }
        let r = replay(&ext, &other, true).unwrap();
        assert_eq!(r.trace.commands, other.commands);
        assert_ne!(
            r.trace.plant, rec.plant,
            "the recorded commands act on the plant"
        );
        // Replaced by the built-in controller that really produced it, on the
        // recorded schedule: the same run again, and said to be a what-if.
        let mut replaced = ext.clone();
        replaced.controller = spec.controller.clone();
        let r = replay(&replaced, &rec, false).unwrap();
        assert!(r.complete);
        assert!(
            r.not_exact
                .iter()
                .any(|w| w.contains("replaced by gain-scheduled")),
            "{:?}",
            r.not_exact
        );
        assert_same(&r.trace, &rec);
        // A sender whose seq does not count its messages cannot be replayed.
        let mut uncounted = rec.clone();
        for c in uncounted.commands.iter_mut() {
            c.header.seq = 0;
        }
        uncounted.commands[1].header.tick = uncounted.commands[0].header.tick;
        let e = replay(&ext, &uncounted, true).unwrap_err();
        assert!(e.0.contains("header.seq must be its own count"), "{e}");
    }

    #[test]
    fn an_in_process_run_replays_bit_for_bit() {
        let spec = spec();
        let rec = crate::inprocess::run(&spec, 1).unwrap();
        let r = replay(&spec, &rec, true).unwrap();
        assert!(r.complete && r.not_exact.is_empty(), "{:?}", r.not_exact);
        assert_eq!(r.trace.plant, rec.plant);
        assert_eq!(r.trace.sensors, rec.sensors);
        assert_eq!(r.trace.actuator, rec.actuator);
        assert_eq!(r.trace.commands, rec.commands);
        assert_eq!(r.trace.controller, rec.controller);
    }
}

// ---------------------------------------------------------------------------
// Reading a recording, and the `rig replay` command
// ---------------------------------------------------------------------------

/// Copies the bus bookkeeping of `group` (seq, stamps, consumption map) from
/// the recording into `msgs` (already read from the signal groups, on the
/// same rows). `Ok(false)` when the recording has no bookkeeping (older runs).
fn merge_bus<T: Default + HasHeader>(
    t: &viewer::rrd::Trace,
    group: &'static hil_core::signals::Group<T>,
    msgs: &mut Vec<T>,
    copy: fn(&mut T, &T),
) -> anyhow::Result<bool> {
    fn hdr<T: HasHeader>(m: &mut T) -> &mut Header {
        m.header_mut()
    }
    let Some(mut bus) = t.messages(&[group], hdr::<T>)? else {
        return Ok(false);
    };
    if !t.has_footer {
        // A writer stopped mid-run flushed the bookkeeping and the signals
        // of the same message separately: the message ends where the
        // shorter of the two ends.
        let n = bus.len().min(msgs.len());
        bus.truncate(n);
        msgs.truncate(n);
    }
    anyhow::ensure!(
        bus.len() == msgs.len()
            && bus
                .iter()
                .zip(msgs.iter())
                .all(|(b, m)| b.header().tick == m.header().tick),
        "{}: {}: {} rows, not on the rows of its signals ({})",
        t.path.display(),
        group.entity,
        bus.len(),
        msgs.len()
    );
    for (m, b) in msgs.iter_mut().zip(&bus) {
        let h = *b.header();
        m.header_mut().seq = h.seq;
        m.header_mut().sent_ns = h.sent_ns;
        copy(m, b);
    }
    Ok(true)
}

/// The recorded messages of a `trace.rrd`, with their bus bookkeeping.
/// `Ok((trace, false))` when the recording predates the bookkeeping.
pub fn load_recording(t: &viewer::rrd::Trace) -> anyhow::Result<(RunTrace, bool)> {
    use hil_core::signals;
    let mut rec = crate::trace::trace_from_loaded(t)?;
    let mut all = true;
    all &= merge_bus(t, &signals::PLANT_BUS, &mut rec.plant, |m, b| {
        m.actuator_used = b.actuator_used;
        m.command_used = b.command_used;
    })?;
    all &= merge_bus(t, &signals::SENSORS_BUS, &mut rec.sensors, |_, _| {})?;
    all &= merge_bus(t, &signals::ACTUATOR_BUS, &mut rec.actuator, |m, b| {
        m.sensors_used = b.sensors_used;
        m.command_used = b.command_used;
    })?;
    // The plant publishes its state and its sensors every tick; a file cut
    // mid-write may hold fewer of the latter: the run's record ends there.
    if !t.has_footer && rec.sensors.len() < rec.plant.len() {
        rec.plant.truncate(rec.sensors.len());
    }
    // A controller that sent nothing has neither entity.
    if !rec.commands.is_empty() {
        all &= merge_bus(t, &signals::COMMAND_BUS, &mut rec.commands, |m, b| {
            m.sensors_used = b.sensors_used;
        })?;
    }
    if !rec.controller.is_empty() {
        all &= merge_bus(t, &signals::CONTROLLER_BUS, &mut rec.controller, |_, _| {})?;
    }
    Ok((rec, all))
}

/// `rig replay RUN_DIR [--out DIR] [--set controller.KEY=VALUE] [--profile]`.
#[derive(clap::Args, Debug, Clone)]
pub struct ReplayArgs {
    /// The recorded run's folder (run.json, trace.rrd, summary.json).
    pub run_dir: std::path::PathBuf,
    /// Output folder (default: RUN_DIR/replay).
    #[arg(long)]
    pub out: Option<std::path::PathBuf>,
    /// Change a controller parameter (controller.KEY=VALUE, repeatable) or
    /// replace the controller (controller=NAME, e.g. a built-in one instead
    /// of a recorded external ECU): a what-if on the recorded schedule, no
    /// longer bit-exact.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    /// Also write the measured link ages as a `[links.*]` scenario section
    /// (OUT/links-profile.toml).
    #[arg(long)]
    pub profile: bool,
    #[arg(long)]
    pub quiet: bool,
}

fn bad_input(msg: impl std::fmt::Display) -> anyhow::Error {
    crate::error::bad(msg)
}

/// The recorded spec, with `--set` controller changes applied:
/// `controller.KEY=VALUE` changes a parameter of the recorded controller;
/// `controller=NAME` replaces the recorded controller (an external one
/// included) by a built-in one on the recorded schedule.
fn replay_spec(run_dir: &std::path::Path, sets: &[String]) -> anyhow::Result<(RunSpec, bool)> {
    let path = run_dir.join("run.json");
    let text = std::fs::read_to_string(&path)
        .map_err(|e| bad_input(format!("{}: {e}", path.display())))?;
    let spec: RunSpec = serde_json::from_str(&text)
        .map_err(|e| bad_input(format!("{}: not a run spec: {e}", path.display())))?;
    if sets.is_empty() {
        return Ok((spec, true));
    }
    let mut replacement: Option<String> = None;
    let mut params = Vec::new();
    for s in sets {
        let (key, value) = s.split_once('=').unwrap_or((s.as_str(), ""));
        if key == "controller" {
            let name = value.trim().trim_matches('"').to_string();
            if controller_rt::resolve_controller(&name).is_none() {
                return Err(bad_input(format!(
                    "--set {s}: unknown controller \"{name}\" (known: {})",
                    crate::spec::controller_names()
                )));
            }
            replacement = Some(name);
            continue;
        }
        if !key.starts_with("controller.")
            || key == "controller.name"
            || key == "controller.period_ms"
        {
            return Err(bad_input(format!(
                "--set {s}: replay can change the controller (controller=NAME) and its parameters (controller.KEY=VALUE) only, not its period: the recording fixes the rest"
            )));
        }
        params.push(s.clone());
    }
    let name = replacement
        .clone()
        .unwrap_or_else(|| spec.controller.clone());
    if spec.has_external_controller() && replacement.is_none() {
        return Err(bad_input(format!(
            "--set {}: the recorded controller is external (its outputs replay as recorded): replace it with --set controller=NAME to change parameters",
            params.join(" ")
        )));
    }
    let scenario = if spec.source == "built-in" {
        spec.scenario.clone()
    } else {
        spec.source.clone()
    };
    let mut all = spec.overrides.clone();
    all.extend(params.iter().cloned());
    let changed = RunSpec::resolve(&scenario, Some(&name), &all)?;
    if changed.controller_params.period_ms != spec.controller_params.period_ms {
        return Err(bad_input(format!(
            "--set controller={name}: its period ({} ms) differs from the recorded schedule's ({} ms)",
            changed.controller_params.period_ms, spec.controller_params.period_ms
        )));
    }
    let mut out = spec;
    out.controller = name;
    out.controller_params = changed.0.controller_params;
    out.overrides = all;
    out.overrides
        .extend(replacement.map(|n| format!("controller={n}")));
    Ok((out, false))
}

/// `rig replay`.
pub fn cmd(a: ReplayArgs) -> anyhow::Result<std::process::ExitCode> {
    let dir = &a.run_dir;
    if !dir.is_dir() {
        return Err(bad_input(format!("{}: no such run folder", dir.display())));
    }
    let (spec, exact) = replay_spec(dir, &a.sets)?;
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
    let summary: Option<serde_json::Value> = std::fs::read_to_string(dir.join("summary.json"))
        .ok()
        .and_then(|s| serde_json::from_str(&s).ok());
    let outcome = summary
        .as_ref()
        .and_then(|v| v.get("outcome").and_then(|o| o.as_str()).map(str::to_owned));
    // A refused run (an external process none of whose messages counted)
    // still ran the whole scenario.
    let ran_to_end = |o: &str| o == "completed" || o == "refused";
    let interrupted = outcome.as_deref().is_some_and(|o| !ran_to_end(o));
    // A run that completed left a whole file (footer) with every plant row
    // its summary counts: anything less is a damaged copy, not a short run.
    if outcome.as_deref().is_some_and(ran_to_end) {
        let samples = summary
            .as_ref()
            .and_then(|v| v["trace"]["samples"].as_u64());
        if !t.has_footer || samples.is_some_and(|n| n != rec.plant.len() as u64) {
            return Err(bad_input(format!(
                "{}: truncated: {} plant rows{}, the run's summary.json says {} (completed)",
                rrd.display(),
                rec.plant.len(),
                if t.has_footer { "" } else { " and no footer" },
                samples.map_or("-".into(), |n| n.to_string())
            )));
        }
    }
    let r = replay(&spec, &rec, exact).map_err(|e| bad_input(format!("{}: {e}", rrd.display())))?;
    // An interrupted run (outcome, or a file without its footer: the logger
    // was stopped) replays up to its last complete tick; a finished run
    // whose steps cannot all be replayed has lost part of its record.
    if !r.complete && !interrupted && t.has_footer {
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
    write_trace(&r.trace, &out.join("trace.rrd"), &id, &name)?;
    // The replay checks itself as `rig inspect A --diff B` would: a bit-exact
    // replay that differs from its recording is a bug (or a bus that lost a
    // message the recording cannot show), never a silent success.
    let written = viewer::rrd::read_trace(out.join("trace.rrd"))?;
    let check = viewer::diff(&t, &written, 0.0, 0.0);
    let differing: Vec<String> = check
        .differing()
        // A file without footer is compared on the rows both hold: its last
        // messages may lack their bus bookkeeping (cut between the two).
        .filter(|d| (r.complete && t.has_footer) || d.out_of_tolerance > 0)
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
        .collect();
    let verified = differing.is_empty();
    let controller_period = spec
        .controller_params
        .period_ticks(spec.params.sim.tick_s)
        .map_err(bad_input)?;
    let recorded_links = crate::links::from_trace(&rec, controller_period);
    let report = serde_json::json!({
        "recording": dir.display().to_string(),
        "bit_exact": r.not_exact.is_empty() && verified,
        "not_exact": r.not_exact,
        "equals_recording": verified,
        "differences": differing,
        "complete": r.complete,
        "last_tick": r.last_tick,
        "not_replayed_steps": r.not_replayed,
        "steps": {
            "plant": r.trace.plant.len(), "actuator": r.trace.actuator.len(),
            "controller": r.trace.commands.len(),
        },
        "links": recorded_links,
    });
    std::fs::write(
        out.join("replay.json"),
        serde_json::to_string_pretty(&report)? + "\n",
    )?;
    if a.profile {
        let text = crate::links::profile_toml(
            &recorded_links,
            spec.params.sim.tick_s,
            &dir.display().to_string(),
        );
        std::fs::write(out.join("links-profile.toml"), text)?;
    }
    if !a.quiet {
        println!(
            "replayed {} plant ticks, {} actuator and {} controller steps of {} -> {}",
            r.trace.plant.len(),
            r.trace.actuator.len(),
            r.trace.commands.len(),
            dir.display(),
            out.join("trace.rrd").display()
        );
        if !r.complete {
            println!(
                "the recording ends early (interrupted run): replayed up to plant tick {}, the last complete tick; {} recorded steps after it not replayed",
                r.last_tick.map_or("-".into(), |t| t.to_string()),
                r.not_replayed
            );
        } else if !t.has_footer {
            println!(
                "the recording has no footer (its logger stopped mid-write: an interrupted run): every plant tick replayed; rows without their bus bookkeeping are not"
            );
        }
        if exact && !verified {
            println!(
                "the replay DIFFERS from the recording ({} series; `rig inspect {} --diff {}` shows them):",
                differing.len(),
                rrd.display(),
                out.join("trace.rrd").display()
            );
            for d in differing.iter().take(5) {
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
        for l in crate::links::describe(&recorded_links) {
            println!("  {l}");
        }
        if a.profile {
            println!("link profile: {}", out.join("links-profile.toml").display());
        }
    }
    assess_replay(&spec, &written, &out, a.quiet)?;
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
    if exact && !verified {
        return Ok(std::process::ExitCode::from(crate::error::EXIT_FAILED));
    }
    Ok(std::process::ExitCode::SUCCESS)
}

/// The recorded scenario's signal assessments and baseline, judged on the
/// replay's trace (`OUT/assess.json`): a what-if replay is judged by the
/// same requirements as the run. Timing is not judged (a replay runs in
/// one thread).
fn assess_replay(
    spec: &RunSpec,
    written: &viewer::rrd::Trace,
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
    let v = crate::assess::run::judge_trace(
        written,
        spec,
        None,
        None,
        &asked,
        Some(&out.join(crate::assess::run::OVERLAY)),
    );
    crate::assess::run::write(out, &v)?;
    if !quiet {
        crate::expect::assessed::print(&v);
    }
    Ok(())
}
