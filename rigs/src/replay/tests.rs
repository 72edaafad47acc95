//! The replay core against runs it must reproduce bit for bit: a
//! realtime-like run in one thread with link faults, an in-process run, a
//! run with an external ECU; and a what-if that must not.

use actuator_model::task::ActuatorTask;
use controller_rt::task::ControllerTask;
use hil_core::link::LinkFaults;
use hil_core::msg::{ActuatorState, ClutchCommand, Sensors};
use hil_core::schedule::Task;
use plant_rt::PlantTask;

use super::core::replay;
use crate::spec::RunSpec;
use crate::trace::RunTrace;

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
    let (mut to_act_s, mut to_ctl_s) = (Vec::<(u64, Sensors)>::new(), Vec::<(u64, Sensors)>::new());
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
