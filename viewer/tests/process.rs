//! The real `viewer` binary against a fake rig on its own iceoryx2 instance:
//! the test publishes the plant, actuator and controller topics itself (with
//! synthetic, valid values known per tick), and reads the `.rrd` and status
//! JSON the viewer leaves behind.

use std::path::Path;
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use hil_bus::services::{
    self, events, topic, Bus, EventListener, EVENT_ID_STOP, TICK_EVENT_ID_MODULUS,
    VIEWER_ACK_EVERY_TICKS,
};
use hil_core::msg::{
    self, ActuatorState, ClutchCommand, ControllerState, Header, Percentiles, PlantState, Sensors,
    TimingReport,
};
use hil_core::topology::TaskId;
use iceoryx2::service::port_factory::PortFactory as _; // dynamic_config()
use viewer::{read_trace, TraceWriter};

const SESSION: u64 = 42;
const TICKS: u64 = 3000;

const PERIOD_NS: u64 = 1_000_000;
const CONTROLLER_EVERY: u64 = 10;
const TIMING_EVERY: u64 = 1000;

// ---------------------------------------------------------------------------
// Synthetic messages: deterministic in the tick, different per field, and
// valid (inside every `msg::limits` range), so the viewer must log them all.
// ---------------------------------------------------------------------------

fn header(k: u64) -> Header {
    header_seq(k, k)
}

/// `seq`: the sender's own message count (1 kHz topics: the tick; 100 Hz:
/// tick / 10; timing: tick / 1000).
fn header_seq(k: u64, seq: u64) -> Header {
    Header {
        seq: seq as u32,
        session_id: SESSION,
        tick: k,
        sim_time_ns: k * PERIOD_NS,
        plant_stamp_ns: 1_000_000_000 + k * PERIOD_NS,
        sent_ns: 1_000_000_000 + k * PERIOD_NS + 2_000,
        ..Default::default()
    }
}

/// A valid, positive value (1 + field .. 1.5 + field), smooth in `k`.
fn u(k: u64, field: u32) -> f64 {
    let f = f64::from(field);
    1.0 + f + 0.25 * (1.0 + (k as f64 * 1e-3 * (f + 1.0)).sin())
}

fn plant_overrun(k: u64) -> bool {
    k % 997 == 500
}

fn controller_overrun(k: u64) -> bool {
    k == 1230
}

fn plant(k: u64) -> PlantState {
    PlantState {
        header: header(k),
        engine_torque_nm: u(k, 0),
        engine_speed_rad_s: u(k, 1),
        clutch_disc_speed_rad_s: u(k, 2),
        clutch_slip_speed_rad_s: u(k, 3),
        clutch_friction_torque_nm: u(k, 4),
        clutch_capacity_nm: u(k, 5),
        clamp_force_n: u(k, 6),
        damper_twist_rad: u(k, 7),
        damper_torque_nm: u(k, 8),
        transmission_speed_rad_s: u(k, 9),
        shaft_twist_rad: u(k, 10),
        shaft_torque_nm: u(k, 11),
        wheel_speed_rad_s: u(k, 12),
        tire_slip: u(k, 13),
        tire_force_n: u(k, 14),
        vehicle_speed_mps: u(k, 15),
        vehicle_accel_mps2: u(k, 16),
        vehicle_position_m: u(k, 17),
        clutch_work_j: u(k, 18),
        clutch_slip_angle_rad: u(k, 19),
        clutch_stuck: ((k / 100) % 2) as u32,
        backlash_contact: ((k / 37) % 2) as u32,
        overrun: u32::from(plant_overrun(k)),
        _pad: 0,
        ..Default::default()
    }
}

fn sensors(k: u64) -> Sensors {
    Sensors {
        header: header(k),
        engine_speed_rad_s: u(k, 20),
        wheel_speed_rad_s: u(k, 21),
        vehicle_speed_mps: 10.0,
        engine_torque_demand_nm: u(k, 22),
        engine_torque_nm: u(k, 23),
        road_gradient_rad: 0.1 * (k as f64 * 1e-3).sin(),
        gear: ((k / 500) % 5 + 1) as u32,
        _pad: 0,
    }
}

fn actuator(k: u64) -> ActuatorState {
    ActuatorState {
        header: header(k),
        clamp_force_n: u(k, 25),
        clamp_force_cmd_n: u(k, 26),
        command_age_s: u(k, 27),
        command_stamp_ns: 1_000_000_000 + k * PERIOD_NS,
        failsafe: u32::from(k % 700 < 5),
        overrun: 0,
        ..Default::default()
    }
}

fn controller(k: u64) -> ControllerState {
    ControllerState {
        header: header_seq(k, k / CONTROLLER_EVERY),
        desired_accel_mps2: u(k, 30),
        measured_accel_mps2: u(k, 31),
        gain: u(k, 32),
        clutch_torque_limit_nm: u(k, 33),
        clamp_force_cmd_n: u(k, 34),
        engine_torque_limit_nm: u(k, 35),
        mode: ((k / 10) % 3) as u32,
        overrun: u32::from(controller_overrun(k)),
        sensor_tick: k.saturating_sub(1),
        repeated_samples: (k / 100) as u32,
        late_samples: (k / 50) as u32,
    }
}

fn command(k: u64) -> ClutchCommand {
    ClutchCommand {
        header: header_seq(k, k / CONTROLLER_EVERY),
        clamp_force_cmd_n: u(k, 36),
        engine_torque_limit_nm: u(k, 37),
        engine_limit_active: ((k / 20) % 2) as u32,
        _pad: 0,
        ..Default::default()
    }
}

fn timing(k: u64, process: TaskId) -> TimingReport {
    let p = process as u64;
    let pct = |base: u32| Percentiles {
        min: u(k, base),
        p50: u(k, base + 1),
        p99: u(k, base + 2),
        p999: u(k, base + 3),
        max: u(k, base + 4),
    };
    TimingReport {
        header: header_seq(k, k / TIMING_EVERY),
        process: process as u32,
        is_final: 0,
        cycles: k + 1 + p,
        deadline_misses: k / 1000 + p,
        max_consecutive_misses: p + 1,
        rejected_messages: 3 * p,
        send_failures: 0,
        receive_failures: 0,
        cycle_allocations: 0,
        wake_late_us: pct(40),
        exec_us: pct(45),
        period_jitter_us: pct(50),
        e2e_latency_us: pct(55),
    }
}

const PROCESSES: [TaskId; 3] = [TaskId::Plant, TaskId::Actuator, TaskId::Controller];

/// What the viewer should have written for `ticks`: the same messages fed
/// straight into a `TraceWriter` (overrun markers as the viewer sets them).
fn write_reference(path: &Path, ticks: impl Iterator<Item = u64>) {
    let mut w = TraceWriter::create(path, "42").unwrap();
    for k in ticks {
        w.plant_state(&plant(k)).unwrap();
        if plant_overrun(k) {
            w.mark_overrun(TaskId::Plant, k, k * PERIOD_NS).unwrap();
        }
        w.sensors(&sensors(k)).unwrap();
        w.actuator(&actuator(k)).unwrap();
        if k % CONTROLLER_EVERY == 0 {
            w.command(&command(k)).unwrap();
            w.controller(&controller(k)).unwrap();
            if controller_overrun(k) {
                w.mark_overrun(TaskId::Controller, k, k * PERIOD_NS)
                    .unwrap();
            }
        }
        if k % TIMING_EVERY == 0 {
            for p in PROCESSES {
                w.timing(&timing(k, p)).unwrap();
            }
        }
    }
    w.finish().unwrap();
}

/// The one instance guard of the workspace's tests (`tests/src/lib.rs`):
/// unique per test process and tag; dropped last, it cleans up dead nodes
/// and the instance's files in /dev/shm.
type TestId = clutch_hil_tests::InstanceId;

/// The viewer child; killed (and reaped) if the test fails early.
struct ViewerChild(Option<Child>);

impl ViewerChild {
    fn spawn(id: &str, mode: &str, dir: &Path, extra: &[&str]) -> Self {
        let child = Command::new(env!("CARGO_BIN_EXE_viewer"))
            .args([
                "--instance",
                id,
                "--session",
                &SESSION.to_string(),
                "--mode",
                mode,
            ])
            .arg("--out")
            .arg(dir.join("trace.rrd"))
            .arg("--status")
            .arg(dir.join("viewer.json"))
            .args(extra)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("starting the viewer binary");
        Self(Some(child))
    }

    fn pid(&self) -> i32 {
        self.0.as_ref().unwrap().id() as i32
    }

    /// Waits for the exit; returns status, stdout and stderr.
    fn wait(mut self, timeout: Duration) -> (ExitStatus, String, String) {
        let mut child = self.0.take().unwrap();
        let t0 = Instant::now();
        loop {
            if child.try_wait().unwrap().is_some() {
                let out = child.wait_with_output().unwrap();
                return (
                    out.status,
                    String::from_utf8_lossy(&out.stdout).into_owned(),
                    String::from_utf8_lossy(&out.stderr).into_owned(),
                );
            }
            if t0.elapsed() > timeout {
                let _ = child.kill();
                let out = child.wait_with_output().unwrap();
                panic!(
                    "viewer did not exit within {timeout:?}; stderr:\n{}",
                    String::from_utf8_lossy(&out.stderr)
                );
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }
}

impl Drop for ViewerChild {
    fn drop(&mut self) {
        if let Some(mut c) = self.0.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// The test's side of the rig: publishers of every topic the viewer reads.
struct FakeRig {
    plant: services::TopicPublisher<msg::PlantState>,
    sensors: services::TopicPublisher<msg::Sensors>,
    actuator: services::TopicPublisher<msg::ActuatorState>,
    command: services::TopicPublisher<msg::ClutchCommand>,
    controller: services::TopicPublisher<msg::ControllerState>,
    timing: services::TopicPublisher<msg::TimingReport>,
    control: services::TopicPublisher<msg::RigControl>,
    bus: Bus,
}

impl FakeRig {
    fn new(id: &str) -> Self {
        let bus = Bus::open(id, "fake-rig").unwrap();
        Self {
            plant: bus.publisher::<topic::PlantState>().unwrap(),
            sensors: bus.publisher::<topic::PlantSensors>().unwrap(),
            actuator: bus.publisher::<topic::ActuatorState>().unwrap(),
            command: bus.publisher::<topic::ControllerCommand>().unwrap(),
            controller: bus.publisher::<topic::ControllerState>().unwrap(),
            timing: bus.publisher::<topic::TimingReport>().unwrap(),
            control: bus.publisher::<topic::RigControl>().unwrap(),
            bus,
        }
    }

    /// Waits, as the rig does, until the viewer's subscribers are connected.
    fn wait_for_viewer(&self) {
        let svc = self.bus.topic::<topic::PlantState>().unwrap();
        assert!(
            services::wait_for_subscribers(&svc, 1, Duration::from_secs(30)),
            "the viewer never subscribed to plant/state"
        );
    }

    /// Everything of tick `k`, as plant, actuator and controller would send it.
    fn publish_tick(&self, k: u64) {
        self.plant.send_copy(plant(k)).unwrap();
        self.sensors.send_copy(sensors(k)).unwrap();
        self.actuator.send_copy(actuator(k)).unwrap();
        if k.is_multiple_of(CONTROLLER_EVERY) {
            self.controller.send_copy(controller(k)).unwrap();
            self.command.send_copy(command(k)).unwrap();
        }
        if k.is_multiple_of(TIMING_EVERY) {
            for p in PROCESSES {
                self.timing.send_copy(timing(k, p)).unwrap();
            }
        }
    }

    fn stop(&self) {
        self.control
            .send_copy(msg::RigControl::new(SESSION, 1, true))
            .unwrap();
    }
}

/// Counts flow-control acks (ignoring iceoryx2's notifier created/dropped
/// events) and checks each id names a multiple of the ack interval.
struct AckListener {
    listener: EventListener,
    acks: u64,
    ids: Vec<usize>,
}

impl AckListener {
    fn collect(&mut self, timeout: Duration) {
        let (acks, ids) = (&mut self.acks, &mut self.ids);
        self.listener
            .timed_wait(
                |a| {
                    if a.id.as_value() < EVENT_ID_STOP {
                        *acks += a.count;
                        ids.push(a.id.as_value());
                    }
                },
                timeout,
            )
            .unwrap();
    }

    /// The plant's rule: before publishing tick `n·W` (n ≥ 2) wait for n − 1 acks.
    fn wait_before(&mut self, k: u64) {
        let w = VIEWER_ACK_EVERY_TICKS;
        if k < 2 * w || !k.is_multiple_of(w) {
            return;
        }
        let need = k / w - 1;
        let t0 = Instant::now();
        while self.acks < need {
            assert!(
                t0.elapsed() < Duration::from_secs(30),
                "no ack {need} before tick {k} (have {})",
                self.acks
            );
            self.collect(Duration::from_millis(100));
        }
    }
}

fn read_status(dir: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(dir.join("viewer.json")).expect("status JSON written");
    serde_json::from_str(&text).expect("status is JSON")
}

/// Lockstep: 3000 ticks published as fast as the flow control allows, plus
/// invalid samples that must be rejected, then a stop. Nothing is lost: the
/// trace holds exactly ticks 0..3000 of every 1 kHz signal (and every 10th
/// of the 100 Hz ones), bit for bit, with the plant overrun markers.
#[test]
fn lockstep_logs_everything_and_rejects_bad_samples() {
    let id = TestId::tagged("ls");
    let dir = tempfile::tempdir().unwrap();
    let rig = FakeRig::new(id.as_str());
    let ack_svc = rig.bus.event(&events::VIEWER_DONE).unwrap();
    // the listener exists before the viewer's notifier does: no ack is missed
    let mut acks = AckListener {
        listener: ack_svc.listener_builder().create().unwrap(),
        acks: 0,
        ids: Vec::new(),
    };

    let viewer = ViewerChild::spawn(id.as_str(), "lockstep", dir.path(), &[]);
    rig.wait_for_viewer();
    assert_eq!(
        ack_svc.dynamic_config().number_of_notifiers(),
        1,
        "lockstep viewer has its ack notifier"
    );

    let mut bad_sent = [0u64; 4]; // plant/state, plant/sensors, controller/state, controller/command
    for k in 0..TICKS {
        acks.wait_before(k);
        rig.publish_tick(k);
        // invalid extras; their ticks must neither be logged nor count as gaps or acks
        if k == 100 {
            let mut p = plant(k);
            p.header.session_id = SESSION + 1;
            p.header.tick = 1_000_000; // wrong session: a far-away tick must not matter
            rig.plant.send_copy(p).unwrap();
            bad_sent[0] += 1;
        }
        if k == 200 {
            let mut p = plant(k);
            p.engine_speed_rad_s = f64::NAN;
            rig.plant.send_copy(p).unwrap();
            bad_sent[0] += 1;
        }
        if k == 300 {
            let mut s = sensors(k);
            s.wheel_speed_rad_s = f64::INFINITY;
            rig.sensors.send_copy(s).unwrap();
            bad_sent[1] += 1;
        }
        if k == 400 {
            let mut c = controller(k);
            c.header.session_id = 7;
            rig.controller.send_copy(c).unwrap();
            let mut c = controller(k);
            c.gain = f64::NAN;
            rig.controller.send_copy(c).unwrap();
            bad_sent[2] += 2;
            let mut c = command(k);
            c.clamp_force_cmd_n = -5.0; // out of range
            rig.command.send_copy(c).unwrap();
            bad_sent[3] += 1;
        }
    }
    // a stop of another session is rejected, ours ends the run
    rig.control
        .send_copy(msg::RigControl::new(SESSION + 1, 1, true))
        .unwrap();
    rig.stop();
    let (status, stdout, stderr) = viewer.wait(Duration::from_secs(60));
    assert!(
        status.success(),
        "viewer exit {status:?}; stderr:\n{stderr}"
    );
    assert!(
        stdout.is_empty() && stderr.is_empty(),
        "viewer printed: {stdout}{stderr}"
    );

    // every due ack came, each exactly once, with the tick's event id
    acks.collect(Duration::from_millis(200));
    let w = VIEWER_ACK_EVERY_TICKS;
    let due: Vec<usize> = (1..=(TICKS - 1) / w)
        .map(|n| ((n * w) % TICK_EVENT_ID_MODULUS) as usize)
        .collect();
    assert_eq!(
        acks.acks,
        due.len() as u64,
        "one ack per positive multiple of {w}"
    );
    let (mut got_ids, mut want_ids) = (acks.ids.clone(), due.clone());
    got_ids.sort_unstable();
    want_ids.sort_unstable();
    assert_eq!(got_ids, want_ids, "ack ids are tick_event_id(n·W)");

    let trace = read_trace(dir.path().join("trace.rrd")).unwrap();
    assert!(trace.has_footer, "the viewer finished the file");
    assert_eq!(trace.stopped_early, None);
    assert_eq!(trace.recording_id.as_deref(), Some("42"));
    let vehicle = trace.entity("/vehicle").unwrap();
    assert_eq!(
        vehicle.tick,
        (0..TICKS as i64).collect::<Vec<_>>(),
        "exactly ticks 0..3000"
    );
    // values: bit for bit what was sent, checked directly for a few series…
    for (i, k) in (0..TICKS).enumerate() {
        let (p, v) = (plant(k), &vehicle.values);
        assert_eq!(vehicle.sim_time_ns[i], (k * PERIOD_NS) as i64);
        assert_eq!(
            v[vehicle.index_of("vehicle_accel").unwrap()][i].to_bits(),
            p.vehicle_accel_mps2.to_bits()
        );
        assert_eq!(
            v[vehicle.index_of("wheel_speed").unwrap()][i].to_bits(),
            p.wheel_speed_rad_s.to_bits()
        );
    }
    let (t, gear) = trace.series("/sensors", "gear").unwrap();
    assert_eq!(t.len(), TICKS as usize);
    assert!((0..TICKS).all(|k| gear[k as usize] == f64::from(sensors(k).gear)));
    let (t, gain) = trace.series("/controller", "gain").unwrap();
    assert_eq!(t.len(), (TICKS / CONTROLLER_EVERY) as usize);
    assert!((0..TICKS)
        .step_by(10)
        .enumerate()
        .all(|(i, k)| gain[i].to_bits() == controller(k).gain.to_bits()));
    let (_, cycles) = trace.series("/timing/actuator", "cycles").unwrap();
    assert_eq!(cycles, [1.0 + 1.0, 1001.0 + 1.0, 2001.0 + 1.0]);
    let marks = |e: &str| trace.entity(e).map(|e| e.tick.clone()).unwrap_or_default();
    assert_eq!(
        marks("/timing/overruns/plant"),
        (0..TICKS as i64)
            .filter(|&k| plant_overrun(k as u64))
            .collect::<Vec<_>>()
    );
    assert_eq!(marks("/timing/overruns/controller"), vec![1230]);
    assert!(trace.entity("/timing/overruns/actuator").is_none());
    // …and for every series: equal to the same messages written in-process
    let reference = dir.path().join("reference.rrd");
    write_reference(&reference, 0..TICKS);
    let report = viewer::diff(&trace, &read_trace(&reference).unwrap(), 0.0, 0.0);
    assert!(
        report.is_equal(),
        "viewer trace differs from the reference:\n{report}"
    );
    assert_eq!(
        trace.entities.keys().collect::<Vec<_>>(),
        read_trace(&reference)
            .unwrap()
            .entities
            .keys()
            .collect::<Vec<_>>()
    );

    let s = read_status(dir.path());
    assert_eq!(s["samples"], TICKS);
    assert_eq!(s["dropped"], 0);
    assert_eq!(s["first_tick"], 0);
    assert_eq!(s["last_tick"], TICKS - 1);
    assert_eq!(s["counts"]["plant"], TICKS);
    assert_eq!(s["counts"]["sensors"], TICKS);
    assert_eq!(s["counts"]["actuator"], TICKS);
    assert_eq!(s["counts"]["controller"], TICKS / CONTROLLER_EVERY);
    assert_eq!(s["counts"]["command"], TICKS / CONTROLLER_EVERY);
    assert_eq!(s["counts"]["timing"], 3 * TICKS / TIMING_EVERY);
    assert_eq!(
        s["counts"]["overruns"],
        (0..TICKS).filter(|&k| plant_overrun(k)).count() as u64 + 1
    );
    for t in [
        "plant/state",
        "plant/sensors",
        "actuator/state",
        "controller/state",
        "controller/command",
    ] {
        assert_eq!(s["dropped_by_topic"][t], 0, "{t} dropped");
    }
    assert_eq!(s["rejected_by_topic"]["plant/state"], bad_sent[0]);
    assert_eq!(s["rejected_by_topic"]["plant/sensors"], bad_sent[1]);
    assert_eq!(s["rejected_by_topic"]["controller/state"], bad_sent[2]);
    assert_eq!(s["rejected_by_topic"]["controller/command"], bad_sent[3]);
    assert_eq!(s["rejected_by_topic"]["actuator/state"], 0);
    assert_eq!(s["rejected_by_topic"]["timing/report"], 0);
    assert_eq!(s["rejected_by_topic"]["rig/control"], 1);
    assert_eq!(s["received_by_topic"]["plant/state"], TICKS + bad_sent[0]);
    assert_eq!(s["acks_sent"], due.len() as u64);
    assert_eq!(s["mode"], "lockstep");
    assert_eq!(s["end"], "stop");
    assert!(s["last_reject_by_topic"]["plant/state"]
        .as_str()
        .unwrap()
        .contains("engine_speed_rad_s"));
}

/// Realtime: no flow control (no notifier); ticks 100..110 are skipped on
/// purpose and reported as dropped, on every 1 kHz topic.
#[test]
fn realtime_reports_skipped_ticks_as_dropped() {
    let id = TestId::tagged("rt");
    let dir = tempfile::tempdir().unwrap();
    let rig = FakeRig::new(id.as_str());
    let ack_svc = rig.bus.event(&events::VIEWER_DONE).unwrap();

    let viewer = ViewerChild::spawn(id.as_str(), "realtime", dir.path(), &[]);
    rig.wait_for_viewer();
    assert_eq!(
        ack_svc.dynamic_config().number_of_notifiers(),
        0,
        "realtime viewer never acks"
    );

    for k in (0..TICKS).filter(|k| !(100..110).contains(k)) {
        rig.publish_tick(k);
        if k % 200 == 199 {
            // paced well inside the 2048-sample buffers: the viewer is not waited for
            std::thread::sleep(Duration::from_millis(20));
        }
    }
    rig.stop();
    let (status, _, stderr) = viewer.wait(Duration::from_secs(60));
    assert!(
        status.success(),
        "viewer exit {status:?}; stderr:\n{stderr}"
    );

    let s = read_status(dir.path());
    assert_eq!(s["dropped"], 10);
    assert_eq!(s["samples"], TICKS - 10);
    assert_eq!(s["first_tick"], 0);
    assert_eq!(s["last_tick"], TICKS - 1);
    assert_eq!(s["dropped_by_topic"]["plant/state"], 10);
    assert_eq!(s["dropped_by_topic"]["plant/sensors"], 10);
    assert_eq!(s["dropped_by_topic"]["actuator/state"], 10);
    assert_eq!(
        s["dropped_by_topic"]["controller/state"], 1,
        "tick 100 of the 100 Hz stream"
    );
    // The same from the senders' numbering (`header.seq`), per topic.
    for (t, sent, lost) in [
        ("plant/state", TICKS, 10),
        ("actuator/state", TICKS, 10),
        ("controller/command", TICKS / CONTROLLER_EVERY, 1),
    ] {
        let c = &s["topics"][t];
        assert_eq!(
            (
                c["sent_seen"].as_u64(),
                c["logged"].as_u64(),
                c["dropped"].as_u64()
            ),
            (Some(sent), Some(sent - lost), Some(lost)),
            "{t}: {c}"
        );
    }
    assert_eq!(
        s["topics"]["timing/report"]["dropped"], 0,
        "three senders on one topic, each numbered on its own"
    );
    assert_eq!(s["acks_sent"], 0);
    assert_eq!(s["mode"], "realtime");

    let trace = read_trace(dir.path().join("trace.rrd")).unwrap();
    assert!(trace.has_footer);
    let want: Vec<i64> = (0..TICKS as i64)
        .filter(|k| !(100..110).contains(k))
        .collect();
    assert_eq!(trace.entity("/engine").unwrap().tick, want);
    assert_eq!(trace.entity("/sensors").unwrap().tick, want);
}

/// SIGTERM ends the run cleanly (footer, status); a viewer that stops getting
/// data ends by itself after the idle timeout.
#[test]
fn sigterm_and_idle_end_the_run_cleanly() {
    let id = TestId::tagged("end");
    let rig = FakeRig::new(id.as_str());

    // SIGTERM
    let dir = tempfile::tempdir().unwrap();
    let viewer = ViewerChild::spawn(id.as_str(), "realtime", dir.path(), &[]);
    rig.wait_for_viewer();
    for k in 0..100 {
        rig.publish_tick(k);
    }
    std::thread::sleep(Duration::from_millis(200));
    // SAFETY: signalling our own child.
    assert_eq!(unsafe { libc::kill(viewer.pid(), libc::SIGTERM) }, 0);
    let (status, _, stderr) = viewer.wait(Duration::from_secs(30));
    assert!(
        status.success(),
        "viewer exit {status:?}; stderr:\n{stderr}"
    );
    let s = read_status(dir.path());
    assert_eq!(
        (s["samples"].as_u64(), s["dropped"].as_u64()),
        (Some(100), Some(0))
    );
    assert_eq!(s["end"], "signal");
    assert!(read_trace(dir.path().join("trace.rrd")).unwrap().has_footer);

    // idle: data starts at tick 50 (ticks 0..50 count as lost), then stops.
    // A fresh instance: the publishers' history would hand tick 99 to a new viewer.
    let id = TestId::tagged("idle");
    let rig = FakeRig::new(id.as_str());
    let dir = tempfile::tempdir().unwrap();
    let viewer = ViewerChild::spawn(
        id.as_str(),
        "realtime",
        dir.path(),
        &["--idle-timeout-s", "0.5"],
    );
    rig.wait_for_viewer();
    for k in 50..150 {
        rig.publish_tick(k);
    }
    let (status, _, stderr) = viewer.wait(Duration::from_secs(30));
    assert!(
        status.success(),
        "viewer exit {status:?}; stderr:\n{stderr}"
    );
    let s = read_status(dir.path());
    assert_eq!(s["end"], "idle");
    assert_eq!(s["first_tick"], 50);
    assert_eq!(s["dropped"], 50);
    assert!(read_trace(dir.path().join("trace.rrd")).unwrap().has_footer);
}

/// Bad flags: one line on stderr, exit code 2, no file written.
#[test]
fn bad_instance_id_is_a_flag_error() {
    let dir = tempfile::tempdir().unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_viewer"))
        .args([
            "--instance",
            "no spaces",
            "--session",
            "1",
            "--mode",
            "realtime",
            "--out",
        ])
        .arg(dir.path().join("trace.rrd"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
    assert!(stderr.contains("instance id"), "{stderr}");
    assert!(!dir.path().join("trace.rrd").exists());
}

/// CPU time of a process (user + system) from /proc [s].
fn cpu_seconds(pid: i32) -> f64 {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap();
    // fields after the ")" of the command name: state is field 3, utime 14, stime 15
    let rest = &stat[stat.rfind(')').unwrap() + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = f[11].parse::<f64>().unwrap() + f[12].parse::<f64>().unwrap();
    ticks / 100.0 // USER_HZ is 100 on Linux
}

/// Not a pass/fail timing test (run with `--ignored --nocapture`): the
/// viewer's CPU use at a realtime 1 kHz feed of every topic for 5 s.
#[test]
#[ignore]
fn cpu_use_at_1_khz() {
    let id = TestId::tagged("cpu");
    let dir = tempfile::tempdir().unwrap();
    let rig = FakeRig::new(id.as_str());
    let viewer = ViewerChild::spawn(id.as_str(), "realtime", dir.path(), &[]);
    rig.wait_for_viewer();
    let (secs, t0) = (5u64, Instant::now());
    let c0 = cpu_seconds(viewer.pid());
    for k in 0..secs * 1000 {
        let deadline = t0 + Duration::from_millis(k);
        if let Some(d) = deadline.checked_duration_since(Instant::now()) {
            std::thread::sleep(d);
        }
        rig.publish_tick(k);
    }
    let cpu = cpu_seconds(viewer.pid()) - c0;
    let wall = t0.elapsed().as_secs_f64();
    rig.stop();
    let (status, _, stderr) = viewer.wait(Duration::from_secs(30));
    assert!(status.success(), "{stderr}");
    let s = read_status(dir.path());
    println!(
        "viewer CPU at 1 kHz: {:.1} % of one core ({cpu:.2} s in {wall:.2} s); dropped {}",
        100.0 * cpu / wall,
        s["dropped"]
    );
    assert_eq!(s["dropped"], 0);
}
