//! The replay core against runs it must reproduce bit for bit: a
//! realtime-like run in one thread with link faults, one with a restarted
//! actuator and ECU, an in-process run, runs with an external ECU or
//! actuator; and a what-if that must not.

use hil_core::link::LinkFaults;
use hil_core::msg::{ActuatorState, ClutchCommand, ControllerState};
use hil_core::schedule::Arrival;
use hil_core::system::{Message, Transport};
use hil_core::topology::{TaskId, Topology};

use super::core::{replay, Replayer};
use crate::spec::RunSpec;
use crate::trace::RunTrace;

fn spec() -> RunSpec {
    RunSpec::resolve("tip-in", Some("gain-scheduled"), &[]).unwrap()
}

/// A realtime-like bus in one thread: each message reaches each receiver
/// 0–2 wall ticks late after its link's lag (drained then, as the realtime
/// runner does), in send order per receiver; every message is recorded.
struct JitteryBus {
    topology: Topology,
    rnd: Box<dyn FnMut(u64) -> u64>,
    /// (receiver, visible from wall tick, message).
    queue: Vec<(TaskId, u64, Message)>,
    seq: crate::inprocess::Numbering,
    out: RunTrace,
}

/// One process's side of the [`JitteryBus`] at wall tick `k`.
struct Port<'a> {
    bus: &'a mut JitteryBus,
    me: TaskId,
    k: u64,
    /// The stage's phase within the tick (the realtime layout's phases).
    phase_ns: u64,
}

impl Transport for Port<'_> {
    fn arrival(&self, k: u64) -> Arrival {
        Arrival::Drained { wall_tick: k }
    }
    fn stamp_ns(&mut self) -> u64 {
        self.phase_ns += 10;
        1_000_000_000 + self.k * 1_000_000 + self.phase_ns
    }
    fn publish(&mut self, msg: &mut Message) {
        let b = &mut *self.bus;
        b.seq.number(msg);
        b.out.push(*msg);
        for l in b.topology.links {
            if l.topic != msg.topic() || l.to == self.me {
                continue;
            }
            let at = self.k + l.lag_ticks + (b.rnd)(3);
            // A bus keeps the send order: never visible before an earlier one.
            let at = b
                .queue
                .iter()
                .filter(|(to, _, _)| *to == l.to)
                .map(|(_, t, _)| *t)
                .fold(at, u64::max);
            b.queue.push((l.to, at, *msg));
        }
    }
    fn receive(&mut self, sink: &mut dyn FnMut(Message)) {
        let (me, k) = (self.me, self.k);
        self.bus.queue.retain(|(to, at, m)| {
            let due = *to == me && *at <= k;
            if due {
                sink(*m);
            }
            !due
        });
    }
}

/// A realtime-like run in one thread: the three tasks as three processes
/// (one `System` each) on the realtime layout's phases — plant, ECU,
/// actuator — over the [`JitteryBus`]; the plant skips cycles (its tick
/// lags the wall clock), the ECU steps on whatever sensor sample it holds,
/// the actuator on its own tick. What it recorded is all a replay gets.
fn jittery_run(spec: &RunSpec, seed: u64) -> RunTrace {
    jittery_run_with(spec, seed, &[])
}

/// A process killed at wall tick `killed` and started again, fresh, at
/// `restarted` (`rig run --kill … --restart-after`).
struct Restart {
    task: TaskId,
    killed: u64,
    restarted: u64,
}

/// [`jittery_run`] with processes killed and restarted: a dead process
/// steps not and receives nothing; the new one has a fresh task, fresh
/// links and counts its messages from 0 again.
fn jittery_run_with(spec: &RunSpec, seed: u64, restarts: &[Restart]) -> RunTrace {
    let mut x = seed | 1;
    let rnd = move |n: u64| {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        x % n
    };
    let topology = *crate::inprocess::system(spec, 7, None).unwrap().topology();
    let one = |task| crate::inprocess::process_system(spec, 7, topology, task).unwrap();
    let mut plant = one(TaskId::Plant);
    let mut actuator = one(TaskId::Actuator);
    let mut controller = one(TaskId::Controller);
    let mut bus = JitteryBus {
        topology,
        rnd: Box::new(rnd),
        queue: Vec::new(),
        seq: Default::default(),
        out: RunTrace::default(),
    };
    let mut k = 0u64;
    while !plant.done() {
        let skip = (bus.rnd)(50) == 0;
        fn port(bus: &mut JitteryBus, me: TaskId, k: u64, phase_ns: u64) -> Port<'_> {
            Port {
                bus,
                me,
                k,
                phase_ns,
            }
        }
        let mut alive = [true; 3];
        for r in restarts {
            if (r.killed..r.restarted).contains(&k) {
                alive[r.task.index()] = false;
                bus.queue.retain(|(to, _, _)| *to != r.task);
            }
            if k == r.restarted {
                let fresh = one(r.task);
                match r.task {
                    TaskId::Plant => unreachable!("the plant is not restarted"),
                    TaskId::Actuator => {
                        actuator = fresh;
                        bus.seq.restart::<ActuatorState>();
                    }
                    TaskId::Controller => {
                        controller = fresh;
                        bus.seq.restart::<ClutchCommand>();
                        bus.seq.restart::<ControllerState>();
                    }
                }
            }
        }
        if !skip {
            plant
                .step_tick(k, &mut port(&mut bus, TaskId::Plant, k, 0))
                .unwrap();
        }
        if alive[TaskId::Controller.index()] {
            controller
                .step_tick(k, &mut port(&mut bus, TaskId::Controller, k, 300_000))
                .unwrap();
        }
        if alive[TaskId::Actuator.index()] {
            actuator
                .step_tick(k, &mut port(&mut bus, TaskId::Actuator, k, 600_000))
                .unwrap();
        }
        k += 1;
    }
    bus.out
}

fn assert_same(a: &RunTrace, b: &RunTrace) {
    assert_eq!(a.plant.len(), b.plant.len());
    for (x, y) in a.plant.iter().zip(&b.plant) {
        assert_eq!(x, y, "plant tick {}", x.header.tick);
    }
    assert_eq!(a.sensors, b.sensors);
    assert_eq!(a.actuator, b.actuator);
    assert_eq!(a.command, b.command);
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
        assert_windows_replay_the_same(&spec, &rec, true);
        // The faults really changed the run.
        assert_ne!(rec.plant, crate::inprocess::run(&spec, 7).unwrap().plant);
    }
}

/// Both restartable processes restarted in one run: each new life gets a
/// fresh task and fresh links (the new ECU holds N_0 until a sample
/// passes its link; the new actuator starts from its initial state), and
/// the plant steps on through both.
#[test]
fn a_run_with_a_restarted_actuator_and_ecu_replays_bit_for_bit() {
    let mut spec = spec();
    spec.drive.duration_s = 3.0;
    spec.links.sensors_controller = LinkFaults {
        delay_ms: Some(12.0),
        noise_std: Some(0.2),
        seed: Some(5),
        ..Default::default()
    };
    spec.links.controller_actuator = LinkFaults {
        drop_prob: Some(0.1),
        noise_std: Some(50.0),
        seed: Some(6),
        ..Default::default()
    };
    let restarts = [
        Restart {
            task: TaskId::Actuator,
            killed: 1200,
            restarted: 1350,
        },
        Restart {
            task: TaskId::Controller,
            killed: 2000,
            restarted: 2210,
        },
    ];
    let rec = jittery_run_with(&spec, 9, &restarts);
    // A life ends where the sender's seq steps back.
    let restarts_of = |seqs: Vec<u32>| seqs.windows(2).filter(|w| w[1] <= w[0]).count();
    assert_eq!(
        restarts_of(rec.actuator.iter().map(|a| a.header.seq).collect()),
        1
    );
    assert_eq!(
        restarts_of(rec.command.iter().map(|c| c.header.seq).collect()),
        1
    );
    // The restarted ECU held N_0 first: its new link had no sample yet.
    let second_life = 1 + rec
        .command
        .windows(2)
        .position(|w| w[1].header.seq <= w[0].header.seq)
        .unwrap();
    let held = rec.command[second_life..]
        .iter()
        .take_while(|c| c.sensors_used.valid == 0)
        .count();
    assert!(
        held > 0,
        "the restarted ECU holds until a sample passes its link"
    );
    let r = replay(&spec, &rec, true).unwrap();
    assert!(r.complete && r.not_exact.is_empty(), "{:?}", r.not_exact);
    assert_same(&r.trace, &rec);
    assert_windows_replay_the_same(&spec, &rec, true);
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
    assert_ne!(r.trace.command, rec.command, "the new gain acted");
}

/// `spec` as a run with an external ECU (what `rig run --external controller` records).
fn as_external(spec: &RunSpec) -> RunSpec {
    let mut ext = with_external(spec, "controller", 10_000_000);
    ext.controller = crate::spec::EXTERNAL_CONTROLLER.into();
    ext
}

fn with_external(spec: &RunSpec, role: &str, period_ns: u64) -> RunSpec {
    let mut ext = spec.clone();
    ext.external = vec![crate::spec::ExternalSpec {
        role: role.into(),
        abi_version: hil_core::msg::ABI_VERSION,
        period_ns,
        connect_timeout_s: 30.0,
    }];
    ext
}

#[test]
fn an_external_actuator_replays_as_recorded() {
    let spec = spec();
    let rec = jittery_run(&spec, 6);
    let ext = with_external(&spec, "actuator", 1_000_000);
    // Opaque: its recorded states are fed back, plant and ECU re-execute.
    let r = replay(&ext, &rec, true).unwrap();
    assert!(r.complete && r.not_exact.is_empty(), "{:?}", r.not_exact);
    assert_same(&r.trace, &rec);
    assert_windows_replay_the_same(&ext, &rec, true);
    // What it sent is what acts on the plant.
    let mut other = rec.clone();
    for a in other.actuator.iter_mut().filter(|a| a.header.tick > 6100) {
        a.clamp_force_n = 0.0;
    }
    let r = replay(&ext, &other, true).unwrap();
    assert_eq!(r.trace.actuator, other.actuator);
    assert_ne!(r.trace.plant, rec.plant);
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
    assert_windows_replay_the_same(&ext, &rec, true);
    // Without its internals (an ECU that publishes commands only) too.
    let mut bare = rec.clone();
    bare.controller.clear();
    let r = replay(&ext, &bare, true).unwrap();
    assert!(r.complete);
    assert_eq!(r.trace.plant, rec.plant);
    // What it sent is what acts: other commands, another run.
    let mut other = rec.clone();
    for c in other.command.iter_mut().filter(|c| c.header.tick > 6100) {
        c.clamp_force_cmd_n = 1500.0;
    }
    let r = replay(&ext, &other, true).unwrap();
    assert_eq!(r.trace.command, other.command);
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
    for c in uncounted.command.iter_mut() {
        c.header.seq = 0;
    }
    uncounted.command[1].header.tick = uncounted.command[0].header.tick;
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
    assert_eq!(r.trace.command, rec.command);
    assert_eq!(r.trace.controller, rec.controller);
}

/// `rec` cut as a file's windows are ([`viewer::rrd::scan_windows`]):
/// every topic's messages up to each boundary of simulated time in turn.
fn windows(rec: &RunTrace, every_ns: u64) -> Vec<RunTrace> {
    let end = rec
        .messages()
        .map(|m| m.header().sim_time_ns)
        .max()
        .unwrap_or(0);
    let mut out = Vec::new();
    let mut from = 0;
    while from <= end {
        let upto = from + every_ns;
        let mut w = RunTrace::default();
        rec.messages()
            .filter(|m| (from..upto).contains(&m.header().sim_time_ns))
            .for_each(|m| w.push(m));
        out.push(w);
        from = upto;
    }
    out
}

/// The replay given `rec` in windows of 45 ms (a step often waits for the
/// next window's samples) and of 0.7 s equals the replay given it whole.
fn assert_windows_replay_the_same(spec: &RunSpec, rec: &RunTrace, exact: bool) {
    let whole = replay(spec, rec, exact).unwrap();
    for every_ns in [45_000_000, 700_000_000] {
        let mut r = Replayer::new(spec, exact);
        let mut out = RunTrace::default();
        for w in windows(rec, every_ns) {
            r.window(&w).unwrap();
            r.drain().into_iter().for_each(|m| out.push(m));
        }
        assert_eq!(r.needs_whole(), None, "{every_ns} ns");
        let end = r.finish().unwrap();
        assert_same(&out, &whole.trace);
        assert_eq!(
            (
                end.complete,
                end.last_tick,
                end.not_replayed,
                &end.not_exact
            ),
            (
                whole.complete,
                whole.last_tick,
                whole.not_replayed,
                &whole.not_exact
            ),
            "{every_ns} ns"
        );
        assert_eq!(end.plant_steps, whole.trace.plant.len());
    }
}

/// A replay in windows holds the samples a step may still use, not the run:
/// 30 s of 1 kHz topics replay holding a bounded number of them.
#[test]
fn a_replay_in_windows_holds_a_bounded_number_of_samples() {
    let mut spec = spec();
    spec.drive.duration_s = 30.0;
    let rec = crate::inprocess::run(&spec, 1).unwrap();
    let mut r = Replayer::new(&spec, true);
    let mut most = 0;
    let mut replayed = 0;
    for w in windows(&rec, 1_000_000_000) {
        r.window(&w).unwrap();
        replayed += r.drain().len();
        most = most.max(r.held());
    }
    let end = r.finish().unwrap();
    assert!(end.complete);
    assert_eq!(replayed, rec.messages().count());
    assert!(
        most <= super::published::KEPT * 3 + 2_000,
        "held {most} samples of {replayed}"
    );
}
