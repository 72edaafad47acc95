//! A topology change is one edit, and every transport follows it: the same
//! system, built in the test with a zero-lag command link (the ECU's command
//! acts in the tick it was computed), runs identically in-process and in
//! lockstep over real iceoryx2 — here each task on its own thread with its
//! own bus node, exactly the runner the processes use — and differs from
//! the standard topology's run, so the lag really changed.

use std::sync::{Arc, Mutex};
use std::time::Duration;

use clutch_hil_tests::InstanceId;
use hil_bus::config::{LockstepWait, TimingSpec};
use hil_bus::process::{Control, ProcessArgs, RunMode};
use hil_bus::runner::{lockstep, Endpoints, RunConfig};
use hil_bus::services::{topic, Bus};
use hil_core::msg::{PlantState, RigControl, Sensors};
use hil_core::schedule::{PlantIn, PlantOut, Task};
use hil_core::system::System;
use hil_core::topology::{LinkId, TaskId, Topology};
use rig_run::spec::RunSpec;

const SESSION: u64 = 42;

/// The plant, recording every state it publishes.
struct Recorded {
    plant: plant_rt::PlantTask<rig_run::inprocess::AnyPlant>,
    states: Arc<Mutex<Vec<PlantState>>>,
}

impl Task for Recorded {
    type Sample = Sensors;
    type Inputs = PlantIn;
    type Outputs = PlantOut;
    const KIND: TaskId = TaskId::Plant;
    fn sample(&mut self, tick: u64, stamp_ns: u64) -> Sensors {
        self.plant.sample(tick, stamp_ns)
    }
    fn step(&mut self, tick: u64, inputs: &PlantIn, stamp_ns: u64) -> PlantOut {
        let out = self.plant.step(tick, inputs, stamp_ns);
        self.states.lock().unwrap().push(out.state);
        out
    }
    fn done(&self) -> bool {
        self.plant.done()
    }
}

fn spec() -> RunSpec {
    RunSpec::resolve(
        "tip-in",
        Some("gain-scheduled"),
        &["drive.duration_s=7".into()],
    )
    .unwrap()
}

/// The signals compared: everything the plant integrates and its inputs.
fn signals(states: &[PlantState]) -> Vec<(u64, u64, u64, u64)> {
    states
        .iter()
        .map(|s| {
            (
                s.header.tick,
                s.engine_speed_rad_s.to_bits(),
                s.clamp_force_n.to_bits(),
                s.vehicle_accel_mps2.to_bits(),
            )
        })
        .collect()
}

fn in_process(topology: Topology) -> Vec<PlantState> {
    rig_run::inprocess::run_on(&spec(), SESSION, Some(topology))
        .unwrap()
        .0
        .plant
}

fn config(
    instance: &str,
    task: TaskId,
    spec: &RunSpec,
    topology: &Topology,
    wait: LockstepWait,
) -> RunConfig {
    RunConfig {
        args: ProcessArgs {
            instance: instance.to_string(),
            session: SESSION,
            mode: RunMode::Lockstep,
            spec: std::env::temp_dir().join("unused-run.json"),
        },
        task,
        topology: *topology,
        links: spec.links.clone(),
        timing: TimingSpec {
            lockstep_wait: wait,
            ..Default::default()
        },
        tick_s: spec.params.sim.tick_s,
    }
}

/// Lockstep over iceoryx2, one thread per task; the plant's states.
fn lockstep_run(topology: Topology, wait: LockstepWait) -> Vec<PlantState> {
    let instance = InstanceId::new();
    let spec = spec();
    let states = Arc::new(Mutex::new(Vec::new()));
    let mut handles = Vec::new();
    for task in TaskId::ALL {
        let (instance, spec, states) = (instance.to_string(), spec.clone(), states.clone());
        handles.push(std::thread::spawn(move || {
            let mut full = rig_run::inprocess::system(&spec, SESSION, Some(topology)).unwrap();
            let cfg = config(&instance, task, &spec, &topology, wait);
            let bus = Bus::open(&instance, &format!("{task:?}").to_lowercase()).unwrap();
            let mut ep = Endpoints::open(&bus, &topology, task, SESSION).unwrap();
            let mut control = Control::new(&bus, SESSION).unwrap();
            let mut warnings = Vec::new();
            let finish = match task {
                TaskId::Plant => {
                    let plant = Recorded {
                        plant: full.plant.take().unwrap(),
                        states,
                    };
                    let mut s = cfg
                        .system(
                            Some(plant),
                            None::<hil_core::system::remote::Actuator>,
                            None::<hil_core::system::remote::Controller>,
                        )
                        .unwrap();
                    lockstep(&mut s, &mut ep, &bus, &cfg, &mut control, &mut warnings)
                }
                TaskId::Actuator => {
                    let mut s: System<
                        hil_core::system::remote::Plant,
                        _,
                        hil_core::system::remote::Controller,
                    > = cfg.system(None, full.actuator.take(), None).unwrap();
                    lockstep(&mut s, &mut ep, &bus, &cfg, &mut control, &mut warnings)
                }
                TaskId::Controller => {
                    let mut s: System<
                        hil_core::system::remote::Plant,
                        hil_core::system::remote::Actuator,
                        _,
                    > = cfg.system(None, None, full.controller.take()).unwrap();
                    lockstep(&mut s, &mut ep, &bus, &cfg, &mut control, &mut warnings)
                }
            };
            assert!(finish.is_ok(), "{task:?}: {:?}", finish.err());
            assert!(warnings.is_empty(), "{task:?}: {warnings:?}");
        }));
    }
    // The rig's part: the common start time (repeated until every task has
    // seen it; the followers stop on the plant's end event).
    let bus = Bus::open(instance.as_str(), "rig").unwrap();
    let control = bus.publisher::<topic::RigControl>().unwrap();
    let start = hil_bus::rt::now_ns() + 200_000_000;
    while !handles.iter().all(|h| h.is_finished()) {
        let _ = control.send_copy(RigControl::new(SESSION, start, false));
        std::thread::sleep(Duration::from_millis(20));
    }
    for h in handles {
        h.join().unwrap();
    }
    let v = states.lock().unwrap().clone();
    v
}

#[test]
fn a_zero_lag_command_link_runs_identically_in_process_and_in_lockstep() {
    let standard = Topology::standard(10);
    let zero_lag = standard
        .with_lag(LinkId::ControllerActuator, 0)
        .with_lag(LinkId::ControllerPlant, 0);
    let a = in_process(zero_lag);
    assert_eq!(a.len(), 7000);
    let differ = first_difference(&a, &in_process(standard));
    assert!(differ.is_some(), "the lag changed nothing");
    for wait in [LockstepWait::Event, LockstepWait::Spin] {
        let b = lockstep_run(zero_lag, wait);
        assert_eq!(
            first_difference(&a, &b),
            None,
            "{wait:?}: lockstep differs from in-process"
        );
    }
    // And the standard topology, for the same check on the documented order.
    let b = lockstep_run(standard, LockstepWait::Event);
    assert_eq!(first_difference(&in_process(standard), &b), None);
}

/// The first tick where two runs differ (or where one ends).
fn first_difference(a: &[PlantState], b: &[PlantState]) -> Option<(usize, String)> {
    let (sa, sb) = (signals(a), signals(b));
    if let Some(i) = (0..sa.len().min(sb.len())).find(|&i| sa[i] != sb[i]) {
        return Some((i, format!("{:?} vs {:?}", a[i], b[i])));
    }
    (sa.len() != sb.len()).then(|| {
        (
            sa.len().min(sb.len()),
            format!("{} vs {} ticks", sa.len(), sb.len()),
        )
    })
}
