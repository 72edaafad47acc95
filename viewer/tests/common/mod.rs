//! Synthetic bus messages with known values, shared by the viewer tests.
//!
//! Every value is a deterministic function of the plant tick `k` (1 ms) and
//! the field, so a test can recompute what must have been read back.
#![allow(dead_code)] // each test binary uses a different subset

use std::path::Path;

use hil_core::msg::{
    ActuatorState, ClutchCommand, ControllerState, Header, Percentiles, PlantState, Sensors,
    TimingReport,
};
use hil_core::signals;
use hil_core::topology::TaskId;
use viewer::trace::{SampleCounts, TraceWriter};

/// Plant period [ns].
pub const PERIOD_NS: u64 = 1_000_000;
/// Plant ticks per controller sample (100 Hz).
pub const CONTROLLER_EVERY: u64 = 10;
/// Plant ticks per timing report (1 Hz).
pub const TIMING_EVERY: u64 = 1000;

pub fn header(k: u64) -> Header {
    Header {
        session_id: 42,
        tick: k,
        sim_time_ns: k * PERIOD_NS,
        plant_stamp_ns: 1_000_000_000 + k * PERIOD_NS,
        sent_ns: 1_000_000_000 + k * PERIOD_NS + 3_000,
        ..Default::default()
    }
}

/// A smooth, field-specific value: different for every field and tick.
pub fn v(k: u64, field: u32) -> f64 {
    let f = f64::from(field);
    (k as f64 * 1e-3 * (f + 1.0)).sin() * (10.0 + f) + f * 0.5
}

pub fn plant(k: u64) -> PlantState {
    PlantState {
        header: header(k),
        engine_torque_nm: v(k, 0),
        engine_speed_rad_s: v(k, 1),
        clutch_disc_speed_rad_s: v(k, 2),
        clutch_slip_speed_rad_s: v(k, 3),
        clutch_friction_torque_nm: v(k, 4),
        clutch_capacity_nm: v(k, 5),
        clamp_force_n: v(k, 6),
        damper_twist_rad: v(k, 7),
        damper_torque_nm: v(k, 8),
        transmission_speed_rad_s: v(k, 9),
        shaft_twist_rad: v(k, 10),
        shaft_torque_nm: v(k, 11),
        wheel_speed_rad_s: v(k, 12),
        tire_slip: v(k, 13),
        tire_force_n: v(k, 14),
        vehicle_speed_mps: v(k, 15),
        vehicle_accel_mps2: v(k, 16),
        vehicle_position_m: v(k, 17),
        clutch_work_j: v(k, 18),
        clutch_slip_angle_rad: v(k, 19),
        clutch_stuck: ((k / 100) % 2) as u32,
        backlash_contact: ((k / 37) % 2) as u32,
        overrun: u32::from(is_overrun(k)),
        _pad: 0,
        ..Default::default()
    }
}

pub fn sensors(k: u64) -> Sensors {
    Sensors {
        header: header(k),
        engine_speed_rad_s: v(k, 20),
        wheel_speed_rad_s: v(k, 21),
        vehicle_speed_mps: 10.0,
        engine_torque_demand_nm: v(k, 22),
        engine_torque_nm: v(k, 23),
        road_gradient_rad: v(k, 24),
        gear: ((k / 500) % 5 + 1) as u32,
        _pad: 0,
    }
}

pub fn actuator(k: u64) -> ActuatorState {
    ActuatorState {
        header: header(k),
        clamp_force_n: v(k, 25),
        clamp_force_cmd_n: v(k, 26),
        command_age_s: v(k, 27),
        command_stamp_ns: 1_000_000_000 + k * PERIOD_NS,
        failsafe: u32::from(k % 700 < 5),
        overrun: 0,
        ..Default::default()
    }
}

pub fn controller(k: u64) -> ControllerState {
    ControllerState {
        header: header(k),
        desired_accel_mps2: v(k, 30),
        measured_accel_mps2: v(k, 31),
        gain: v(k, 32),
        clutch_torque_limit_nm: v(k, 33),
        clamp_force_cmd_n: v(k, 34),
        engine_torque_limit_nm: v(k, 35),
        mode: ((k / 10) % 3) as u32,
        overrun: 0,
        sensor_tick: k.saturating_sub(1),
        repeated_samples: (k / 100) as u32,
        late_samples: (k / 50) as u32,
    }
}

pub fn command(k: u64) -> ClutchCommand {
    ClutchCommand {
        header: header(k),
        clamp_force_cmd_n: v(k, 36),
        engine_torque_limit_nm: v(k, 37),
        engine_limit_active: ((k / 20) % 2) as u32,
        _pad: 0,
        ..Default::default()
    }
}

fn pct(k: u64, base: u32) -> Percentiles {
    Percentiles {
        min: v(k, base),
        p50: v(k, base + 1),
        p99: v(k, base + 2),
        p999: v(k, base + 3),
        max: v(k, base + 4),
    }
}

pub fn timing(k: u64, process: TaskId) -> TimingReport {
    let p = process as u64;
    TimingReport {
        header: header(k),
        process: process as u32,
        is_final: 0,
        cycles: k + 1 + p,
        deadline_misses: k / 1000 + p,
        max_consecutive_misses: p + 1,
        rejected_messages: 3 * p,
        send_failures: 0,
        receive_failures: 0,
        cycle_allocations: 0,
        wake_late_us: pct(k, 40),
        exec_us: pct(k, 45),
        period_jitter_us: pct(k, 50),
        e2e_latency_us: pct(k, 55),
    }
}

/// Ticks at which the plant is marked as overrunning.
pub fn is_overrun(k: u64) -> bool {
    k % 997 == 500
}

/// Feeds ticks `range` of the synthetic run into `w`: every kind of message
/// at its rate, flushing every `flush_every` ticks (after the tick), as the
/// viewer does about once per second.
pub fn feed(w: &mut TraceWriter, range: std::ops::Range<u64>, flush_every: Option<u64>) {
    for k in range {
        w.plant_state(&plant(k)).unwrap();
        w.sensors(&sensors(k)).unwrap();
        w.actuator(&actuator(k)).unwrap();
        if k % CONTROLLER_EVERY == 0 {
            w.controller(&controller(k)).unwrap();
            w.command(&command(k)).unwrap();
        }
        if k % TIMING_EVERY == 0 {
            for p in [TaskId::Plant, TaskId::Actuator, TaskId::Controller] {
                w.timing(&timing(k, p)).unwrap();
            }
        }
        if is_overrun(k) {
            w.mark_overrun(TaskId::Plant, k, k * PERIOD_NS).unwrap();
        }
        if flush_every.is_some_and(|n| (k + 1) % n == 0) {
            w.flush().unwrap();
        }
    }
}

/// Writes and finishes a synthetic trace of `ticks` plant ticks.
pub fn write_finished(path: &Path, ticks: u64) -> SampleCounts {
    let mut w = TraceWriter::create(path, "test-session-42").unwrap();
    feed(&mut w, 0..ticks, Some(1000));
    w.finish().unwrap()
}

/// One series the test checks and how to compute it from tick `k`.
pub struct Expect {
    pub entity: String,
    /// Series name without unit.
    pub name: &'static str,
    /// Ticks per sample.
    pub every: u64,
    pub value: Box<dyn Fn(u64) -> f64>,
}

fn group<T: 'static>(
    out: &mut Vec<Expect>,
    entity: &str,
    g: &'static signals::Group<T>,
    every: u64,
    msg: impl Fn(u64) -> T + Copy + 'static,
) {
    for s in g.signals {
        out.push(Expect {
            entity: entity.to_owned(),
            name: s.name,
            every,
            value: Box::new(move |k| (s.get)(&msg(k))),
        });
    }
}

/// Every signal of the schema ([`hil_core::signals`]), computed from the
/// synthetic message of tick `k`.
pub fn expectations() -> Vec<Expect> {
    let mut out = Vec::new();
    for g in signals::PLANT {
        group(&mut out, g.entity, g, 1, plant);
    }
    group(&mut out, "/sensors", &signals::SENSORS, 1, sensors);
    group(&mut out, "/actuator", &signals::ACTUATOR, 1, actuator);
    group(
        &mut out,
        "/controller",
        &signals::CONTROLLER,
        CONTROLLER_EVERY,
        controller,
    );
    group(
        &mut out,
        "/command",
        &signals::COMMAND,
        CONTROLLER_EVERY,
        command,
    );
    for p in [TaskId::Plant, TaskId::Actuator, TaskId::Controller] {
        let entity = signals::timing_entity(p.name());
        group(
            &mut out,
            &entity,
            &signals::TIMING,
            TIMING_EVERY,
            move |k| timing(k, p),
        );
    }
    out
}

/// Asserts that `trace` holds exactly ticks `0..ticks` of the synthetic run,
/// bit for bit.
pub fn assert_holds_ticks(trace: &viewer::Trace, ticks: u64) {
    for Expect {
        entity,
        name,
        every,
        value: f,
    } in expectations()
    {
        let entity = entity.as_str();
        let (t, values) = trace.series(entity, name).unwrap_or_else(|| {
            panic!(
                "{entity}: {name} missing; entities: {:?}",
                trace.entities.keys()
            )
        });
        let ks: Vec<u64> = (0..ticks).filter(|k| k % every == 0).collect();
        assert_eq!(t.len(), ks.len(), "{entity}: {name}: sample count");
        let e = trace.entity(entity).unwrap();
        for (i, &k) in ks.iter().enumerate() {
            assert_eq!(
                t[i],
                (k * PERIOD_NS) as i64,
                "{entity}: {name}: sim_time of row {i}"
            );
            assert_eq!(e.tick[i], k as i64, "{entity}: {name}: tick of row {i}");
            assert_eq!(
                values[i].to_bits(),
                f(k).to_bits(),
                "{entity}: {name} at tick {k}"
            );
        }
    }
    let overruns: Vec<i64> = (0..ticks)
        .filter(|&k| is_overrun(k))
        .map(|k| k as i64)
        .collect();
    if overruns.is_empty() {
        assert!(trace.entity("/timing/overruns/plant").is_none());
    } else {
        let e = trace
            .entity("/timing/overruns/plant")
            .expect("overrun markers");
        assert_eq!(e.tick, overruns);
        assert!(e.values[0].iter().all(|v| *v == 1.0));
    }
}
