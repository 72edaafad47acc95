//! Property tests of the two input boundaries of the rig (SPEC §11):
//!
//! (a) bus messages: random bytes and random field values (any f64 bit
//!     pattern: NaN, ±Inf, subnormals, huge values) and random session ids
//!     through [`Validate::validate`] and through a faulty [`Link`] — never a
//!     panic, NaN/Inf and wrong sessions always rejected, valid messages
//!     accepted, the link's bookkeeping consistent;
//! (b) scenario files: random TOML-ish text, random mutations of the
//!     built-in tip-in scenario (with every parameter section spelled out),
//!     and random `--set` overrides, through [`RunSpec::resolve`] — never a
//!     panic: always `Ok` or a [`SpecError`] naming a key and a reason.

use std::sync::OnceLock;

use hil_core::link::{Corruptible, JitterDist, Link, LinkFaults};
use hil_core::msg::{
    ActuatorState, ClutchCommand, Header, PlantState, RejectReason, Sensors, Validate, ABI_VERSION,
};
use proptest::prelude::*;
use proptest::test_runner::Config;
use rig_run::spec::RunSpec;

const CASES: u32 = 256;

fn config() -> Config {
    Config {
        cases: CASES,
        failure_persistence: None,
        ..Config::default()
    }
}

// ---------------------------------------------------------------------------
// (a) bus messages
// ---------------------------------------------------------------------------

/// Any f64, weighted towards the interesting ones.
fn any_f64() -> BoxedStrategy<f64> {
    prop_oneof![
        3 => any::<u64>().prop_map(f64::from_bits),
        2 => prop_oneof![Just(f64::NAN), Just(-f64::NAN), Just(f64::INFINITY), Just(f64::NEG_INFINITY)],
        1 => prop_oneof![Just(0.0), Just(-0.0), Just(f64::MIN_POSITIVE), Just(f64::MAX), Just(f64::MIN), Just(1e-310)],
        3 => -5000.0..5000.0f64,
        2 => -2.0e6..2.0e6f64,
    ]
    .boxed()
}

fn any_session() -> impl Strategy<Value = u64> {
    prop_oneof![any::<u64>(), Just(0u64), Just(1u64), Just(u64::MAX)]
}

fn header(session: u64) -> impl Strategy<Value = Header> {
    (
        Just(session),
        any::<u64>(),
        any::<u64>(),
        any::<u64>(),
        any::<u64>(),
    )
        .prop_map(
            |(session_id, tick, sim_time_ns, plant_stamp_ns, sent_ns)| Header {
                session_id,
                tick,
                sim_time_ns,
                plant_stamp_ns,
                sent_ns,
                ..Default::default()
            },
        )
}

fn any_u32() -> impl Strategy<Value = u32> {
    prop_oneof![0u32..8, any::<u32>()]
}

fn sensors(
    h: impl Strategy<Value = Header>,
    f: impl Strategy<Value = f64> + Clone,
    gear: impl Strategy<Value = u32>,
) -> impl Strategy<Value = Sensors> {
    (
        h,
        [f.clone(), f.clone(), f.clone(), f.clone(), f.clone(), f],
        gear,
        any::<u32>(),
    )
        .prop_map(|(header, v, gear, _pad)| Sensors {
            header,
            engine_speed_rad_s: v[0],
            wheel_speed_rad_s: v[1],
            vehicle_speed_mps: v[2],
            engine_torque_demand_nm: v[3],
            engine_torque_nm: v[4],
            road_gradient_rad: v[5],
            gear,
            _pad,
        })
}

fn command(
    h: impl Strategy<Value = Header>,
    force: impl Strategy<Value = f64>,
    torque: impl Strategy<Value = f64>,
    flag: impl Strategy<Value = u32>,
) -> impl Strategy<Value = ClutchCommand> {
    (h, force, torque, flag, any::<u32>()).prop_map(
        |(header, clamp_force_cmd_n, engine_torque_limit_nm, engine_limit_active, _pad)| {
            ClutchCommand {
                header,
                clamp_force_cmd_n,
                engine_torque_limit_nm,
                engine_limit_active,
                _pad,
                ..Default::default()
            }
        },
    )
}

fn actuator(
    h: impl Strategy<Value = Header>,
    f: impl Strategy<Value = f64> + Clone,
    age: impl Strategy<Value = f64>,
    flag: impl Strategy<Value = u32>,
) -> impl Strategy<Value = ActuatorState> {
    (h, f.clone(), f, age, any::<u64>(), flag, any_u32()).prop_map(
        |(
            header,
            clamp_force_n,
            clamp_force_cmd_n,
            command_age_s,
            command_stamp_ns,
            failsafe,
            overrun,
        )| ActuatorState {
            header,
            clamp_force_n,
            clamp_force_cmd_n,
            command_age_s,
            command_stamp_ns,
            failsafe,
            overrun,
            ..Default::default()
        },
    )
}

/// PlantState from 20 floats (in declaration order) and 4 u32.
fn plant_from(header: Header, v: &[f64], u: [u32; 4]) -> PlantState {
    PlantState {
        header,
        engine_torque_nm: v[0],
        engine_speed_rad_s: v[1],
        clutch_disc_speed_rad_s: v[2],
        clutch_slip_speed_rad_s: v[3],
        clutch_friction_torque_nm: v[4],
        clutch_capacity_nm: v[5],
        clamp_force_n: v[6],
        damper_twist_rad: v[7],
        damper_torque_nm: v[8],
        transmission_speed_rad_s: v[9],
        shaft_twist_rad: v[10],
        shaft_torque_nm: v[11],
        wheel_speed_rad_s: v[12],
        tire_slip: v[13],
        tire_force_n: v[14],
        vehicle_speed_mps: v[15],
        vehicle_accel_mps2: v[16],
        vehicle_position_m: v[17],
        clutch_work_j: v[18],
        clutch_slip_angle_rad: v[19],
        clutch_stuck: u[0],
        backlash_contact: u[1],
        overrun: u[2],
        _pad: u[3],
        ..Default::default()
    }
}

fn plant_floats(p: &PlantState) -> [f64; 20] {
    [
        p.engine_torque_nm,
        p.engine_speed_rad_s,
        p.clutch_disc_speed_rad_s,
        p.clutch_slip_speed_rad_s,
        p.clutch_friction_torque_nm,
        p.clutch_capacity_nm,
        p.clamp_force_n,
        p.damper_twist_rad,
        p.damper_torque_nm,
        p.transmission_speed_rad_s,
        p.shaft_twist_rad,
        p.shaft_torque_nm,
        p.wheel_speed_rad_s,
        p.tire_slip,
        p.tire_force_n,
        p.vehicle_speed_mps,
        p.vehicle_accel_mps2,
        p.vehicle_position_m,
        p.clutch_work_j,
        p.clutch_slip_angle_rad,
    ]
}

fn sensor_floats(s: &Sensors) -> [f64; 6] {
    [
        s.engine_speed_rad_s,
        s.wheel_speed_rad_s,
        s.vehicle_speed_mps,
        s.engine_torque_demand_nm,
        s.engine_torque_nm,
        s.road_gradient_rad,
    ]
}

/// Plain old data: the only types the fuzz tests turn into bytes and back.
mod pod {
    use hil_core::msg::{ActuatorState, ClutchCommand, PlantState, Sensors};

    mod sealed {
        pub trait Sealed {}
    }

    /// A `#[repr(C)]` type made only of `u32`, `u64` and `f64` fields (nested
    /// structs included) with no padding bytes: every byte of a value is
    /// initialised, and every bit pattern is a valid value.
    ///
    /// # Safety
    /// Only implement for types with exactly that layout; the size checks next
    /// to each impl pin "no padding" (size = sum of the field sizes).
    pub unsafe trait Pod: Copy + sealed::Sealed {}

    macro_rules! pod {
        ($($t:ty = $size:expr;)*) => {$(
            impl sealed::Sealed for $t {}
            // SAFETY: `$t` is `#[repr(C)]` with only u32/u64/f64 fields (see
            // bus/core/src/msg.rs) and the assertion below shows it has no padding.
            unsafe impl Pod for $t {}
            const _: () = assert!(std::mem::size_of::<$t>() == $size, "padding in a Pod type");
        )*};
    }

    /// The header: 2 × u32 + 5 × u64.
    const HEADER: usize = 2 * 4 + 5 * 8;
    /// A consumption-map entry (`Consumed`): u64 + 2 × u32.
    const CONSUMED: usize = 8 + 2 * 4;
    pod! {
        Sensors = HEADER + 6 * 8 + 2 * 4;
        ClutchCommand = HEADER + 2 * 8 + 2 * 4 + CONSUMED;
        ActuatorState = HEADER + 4 * 8 + 2 * 4 + 2 * CONSUMED;
        PlantState = HEADER + 20 * 8 + 4 * 4 + 2 * CONSUMED;
    }
}
use pod::Pod;

/// A message as its raw bytes.
fn to_bytes<T: Pod>(v: &T) -> Vec<u8> {
    let mut b = vec![0u8; std::mem::size_of::<T>()];
    // SAFETY: `T: Pod` has no padding, so all `size_of::<T>()` bytes of `*v`
    // are initialised; `b` has exactly that length and does not overlap `v`.
    unsafe { std::ptr::copy_nonoverlapping(v as *const T as *const u8, b.as_mut_ptr(), b.len()) };
    b
}

/// A message from raw bytes, as a subscriber would see garbage in shared
/// memory.
fn from_bytes<T: Pod>(b: &[u8]) -> T {
    assert_eq!(b.len(), std::mem::size_of::<T>());
    // SAFETY: `b` holds `size_of::<T>()` initialised bytes (checked above),
    // read unaligned; every bit pattern is a valid `T: Pod`.
    unsafe { std::ptr::read_unaligned(b.as_ptr() as *const T) }
}

/// The properties every message type must have under validation.
fn check_validation<T: Validate>(
    msg: &T,
    own_session: u64,
    probe: u64,
    floats: &[f64],
) -> Result<(), TestCaseError> {
    let r = msg.validate(probe);
    if probe != own_session {
        prop_assert_eq!(
            r,
            Err(RejectReason::WrongSession {
                expected: probe,
                got: own_session
            }),
            "wrong session accepted"
        );
    } else {
        if floats.iter().any(|v| !v.is_finite()) {
            prop_assert!(
                r.is_err(),
                "a message with NaN/Inf was accepted: {:?}",
                floats
            );
        }
        if let Err(RejectReason::WrongSession { .. }) = r {
            prop_assert!(false, "own session rejected as wrong");
        }
    }
    // Display never panics and is one line.
    if let Err(e) = r {
        prop_assert!(!e.to_string().contains('\n'));
    }
    Ok(())
}

/// Two sessions: the message's own, and the one the receiver checks with
/// (equal half of the time).
fn sessions() -> impl Strategy<Value = (u64, u64)> {
    (any_session(), any_session(), any::<bool>())
        .prop_map(|(a, b, same)| (a, if same { a } else { b }))
}

proptest! {
    #![proptest_config(config())]

    #[test]
    fn random_sensors_are_validated_without_panic((own, probe) in sessions(), msg in sensors(header(0), any_f64(), any_u32())) {
        let mut msg = msg;
        msg.header.session_id = own;
        check_validation(&msg, own, probe, &sensor_floats(&msg))?;
    }

    #[test]
    fn random_commands_are_validated_without_panic((own, probe) in sessions(), msg in command(header(0), any_f64(), any_f64(), any_u32())) {
        let mut msg = msg;
        msg.header.session_id = own;
        check_validation(&msg, own, probe, &[msg.clamp_force_cmd_n, msg.engine_torque_limit_nm])?;
    }

    #[test]
    fn random_actuator_states_are_validated_without_panic((own, probe) in sessions(), msg in actuator(header(0), any_f64(), any_f64(), any_u32())) {
        let mut msg = msg;
        msg.header.session_id = own;
        check_validation(&msg, own, probe, &[msg.clamp_force_n, msg.clamp_force_cmd_n, msg.command_age_s])?;
    }

    #[test]
    fn random_plant_states_are_validated_without_panic(
        (own, probe) in sessions(),
        h in header(0),
        v in prop::collection::vec(any_f64(), 20),
        u in [any_u32(), any_u32(), any_u32(), any_u32()],
    ) {
        let mut msg = plant_from(h, &v, u);
        msg.header.session_id = own;
        check_validation(&msg, own, probe, &plant_floats(&msg))?;
    }

    /// Raw garbage as every message type; the session is forced to match half
    /// of the time so the field checks are reached.
    #[test]
    fn random_bytes_as_messages_never_panic(
        bytes in prop::collection::vec(any::<u8>(), 256),
        probe in any_session(),
        force_session in any::<bool>(),
        force_abi in any::<bool>(),
    ) {
        fn as_msg<T: Pod + Validate>(bytes: &[u8], probe: u64, force: bool, force_abi: bool, floats: impl Fn(&T) -> Vec<f64>, hdr: impl Fn(&mut T) -> &mut Header) -> Result<(), TestCaseError> {
            let mut m: T = from_bytes(&bytes[..std::mem::size_of::<T>()]);
            if force { hdr(&mut m).session_id = probe; }
            if force_abi { hdr(&mut m).abi_version = ABI_VERSION; }
            let own = hdr(&mut m).session_id;
            let abi = hdr(&mut m).abi_version;
            if abi != ABI_VERSION {
                // Another ABI version is refused before anything else is read.
                prop_assert_eq!(m.validate(probe), Err(RejectReason::AbiVersion { expected: ABI_VERSION, got: abi }));
                return Ok(());
            }
            check_validation(&m, own, probe, &floats(&m))
        }
        as_msg::<Sensors>(&bytes, probe, force_session, force_abi, |m| sensor_floats(m).to_vec(), |m| &mut m.header)?;
        as_msg::<ClutchCommand>(&bytes, probe, force_session, force_abi, |m| vec![m.clamp_force_cmd_n, m.engine_torque_limit_nm], |m| &mut m.header)?;
        as_msg::<ActuatorState>(&bytes, probe, force_session, force_abi, |m| vec![m.clamp_force_n, m.clamp_force_cmd_n, m.command_age_s], |m| &mut m.header)?;
        as_msg::<PlantState>(&bytes, probe, force_session, force_abi, |m| plant_floats(m).to_vec(), |m| &mut m.header)?;
    }

    /// The validator is not just "reject everything": in-range messages pass.
    #[test]
    fn in_range_messages_are_accepted(
        s in any_session(),
        sens in sensors(header(0), -150.0..150.0f64, 1u32..=5),
        cmd in command(header(0), 0.0..=1.0e6f64, -1.0e5..1.0e5f64, 0u32..=1),
        act in actuator(header(0), 0.0..=1.0e6f64, 0.0..1.0e6f64, 0u32..=1),
        pv in prop::collection::vec(-150.0..150.0f64, 20),
        stuck in 0u32..=1, contact in 0u32..=1,
    ) {
        let (mut sens, mut cmd, mut act) = (sens, cmd, act);
        sens.header.session_id = s;
        sens.road_gradient_rad = sens.road_gradient_rad.clamp(-0.8, 0.8);
        cmd.header.session_id = s;
        act.header.session_id = s;
        let mut pv = pv;
        pv[6] = pv[6].abs(); // clamp force >= 0
        let p = plant_from(Header { session_id: s, ..Default::default() }, &pv, [stuck, contact, 0, 0]);
        prop_assert_eq!(sens.validate(s), Ok(()));
        prop_assert_eq!(cmd.validate(s), Ok(()));
        prop_assert_eq!(act.validate(s), Ok(()));
        prop_assert_eq!(p.validate(s), Ok(()));
    }
}

// --- links ---

fn opt<T: std::fmt::Debug + Clone + 'static>(
    s: impl Strategy<Value = T> + 'static,
) -> BoxedStrategy<Option<T>> {
    prop_oneof![2 => Just(None), 3 => s.prop_map(Some)].boxed()
}

fn delay_like() -> impl Strategy<Value = f64> {
    prop_oneof![4 => 0.0..40.0f64, 1 => (0u32..30).prop_map(f64::from), 1 => any_f64()]
}

fn link_faults() -> impl Strategy<Value = LinkFaults> {
    (
        opt(delay_like()),
        opt(delay_like()),
        opt(prop_oneof![
            Just(JitterDist::Uniform),
            Just(JitterDist::Normal),
            Just(JitterDist::Exponential)
        ]),
        opt(prop_oneof![4 => 0.0..=1.0f64, 1 => any_f64()]),
        opt(prop_oneof![3 => 0.0..0.5f64, 1 => any_f64()]),
        opt(any_f64()),
        opt(prop_oneof![3 => 0.0..100.0f64, 1 => any_f64()]),
        opt(any::<u64>()),
    )
        .prop_map(
            |(
                delay_ms,
                jitter_ms,
                jitter_dist,
                drop_prob,
                stuck_from_s,
                offset,
                noise_std,
                seed,
            )| LinkFaults {
                delay_ms,
                jitter_ms,
                jitter_dist,
                drop_prob,
                stuck_from_s,
                offset,
                noise_std,
                seed,
            },
        )
}

/// One step of a receiver loop: advance the clock by `dt` ticks, maybe send
/// one message, then receive.
#[derive(Debug, Clone)]
struct Step {
    dt: u64,
    send: bool,
    bytes: Vec<u8>,
}

fn steps() -> impl Strategy<Value = Vec<Step>> {
    prop::collection::vec(
        (
            prop_oneof![6 => Just(1u64), 2 => Just(0u64), 1 => 2u64..50],
            prop::bool::weighted(0.8),
            prop::collection::vec(any::<u8>(), 256),
        )
            .prop_map(|(dt, send, bytes)| Step { dt, send, bytes }),
        0..300,
    )
}

/// Drive a link with random messages and check its bookkeeping.
fn drive_link<T: Corruptible + Pod + std::fmt::Debug, const CAP: usize>(
    faults: &LinkFaults,
    period_s: f64,
    start: u64,
    steps: &[Step],
) -> Result<(), TestCaseError> {
    let link = Link::<T, CAP>::new(faults, period_s);
    let mut link = match link {
        Ok(l) => l,
        Err(e) => {
            // Refused, with a reason naming a field or the period; never for a valid config
            // whose delays fit.
            prop_assert!(
                !e.key.is_empty() && !e.reason.is_empty() && !e.to_string().contains('\n')
            );
            return Ok(());
        }
    };
    prop_assert!(
        faults.validate().is_ok(),
        "Link::new accepted what validate rejects: {:?}",
        faults
    );
    let exact = faults.offset.unwrap_or(0.0) == 0.0
        && faults.noise_std.unwrap_or(0.0) == 0.0
        && faults.stuck_from_s.is_none();
    let min_delay = (faults.delay_ms.unwrap_or(0.0) / (period_s * 1000.0)).round() as u64;
    let mut sent: std::collections::BTreeMap<u64, Vec<u8>> = Default::default();
    let mut now = start;
    let mut last_delivered: Option<u64> = None;
    let mut last_sent_tick: Option<u64> = None;
    for s in steps {
        now += s.dt;
        // At most one message per send tick (as every loop of the rig does).
        if s.send && last_sent_tick != Some(now) {
            let m: T = from_bytes(&s.bytes[..std::mem::size_of::<T>()]);
            sent.insert(now, to_bytes(&m));
            link.send(now, m);
            last_sent_tick = Some(now);
        }
        if let Some(d) = link.receive(now) {
            prop_assert_eq!(d.arrival_tick, now);
            prop_assert!(
                d.send_tick <= now,
                "arrived before it was sent: {:?}",
                (d.send_tick, now)
            );
            prop_assert!(
                now - d.send_tick >= min_delay,
                "arrived after {} ticks, fixed delay is {}",
                now - d.send_tick,
                min_delay
            );
            if let Some(l) = last_delivered {
                prop_assert!(d.send_tick > l, "receiver went back in time");
            }
            last_delivered = Some(d.send_tick);
            let original = sent
                .get(&d.send_tick)
                .expect("delivered a message never sent");
            if exact {
                prop_assert_eq!(
                    &to_bytes(&d.value),
                    original,
                    "a perfect link changed the message"
                );
            }
            let latest = link.latest().unwrap();
            prop_assert_eq!(latest.send_tick, d.send_tick);
        }
        let st = link.stats();
        prop_assert_eq!(
            st.sent,
            st.delivered + st.superseded + st.dropped + st.overflowed + link.in_flight() as u64,
            "stats: {:?}",
            st
        );
        prop_assert!(link.in_flight() <= CAP);
    }
    if faults.drop_prob == Some(1.0) {
        prop_assert_eq!(link.stats().delivered, 0);
    }
    Ok(())
}

proptest! {
    #![proptest_config(config())]

    #[test]
    fn random_messages_through_faulty_links_never_panic(
        faults in link_faults(),
        period_s in prop_oneof![8 => Just(0.001f64), 1 => Just(0.01f64), 1 => any_f64()],
        start in prop_oneof![Just(0u64), 0u64..1_000_000_000],
        steps in steps(),
    ) {
        drive_link::<ClutchCommand, 64>(&faults, period_s, start, &steps)?;
        drive_link::<Sensors, 256>(&faults, period_s, start, &steps)?;
        drive_link::<ActuatorState, 8>(&faults, period_s, start, &steps)?;
    }
}

// ---------------------------------------------------------------------------
// (b) scenario files
// ---------------------------------------------------------------------------

/// The built-in tip-in scenario with every section spelled out in full, as a
/// TOML document to mutate.
fn full_tip_in() -> &'static toml::Value {
    static DOC: OnceLock<toml::Value> = OnceLock::new();
    DOC.get_or_init(|| {
        let mut doc: toml::Value = toml::from_str(rig_run::spec::BUILTIN[0].1).unwrap();
        let t = doc.as_table_mut().unwrap();
        t.insert("params".into(), plant_rt::DrivelineParams::default_value());
        let mut ctl = toml::Value::try_from(controller_rt::ControllerParams::default()).unwrap();
        ctl.as_table_mut().unwrap().insert("name".into(), "gain-scheduled".into());
        t.insert("controller".into(), ctl);
        t.insert("actuator".into(), toml::Value::try_from(actuator_model::ActuatorParams::default()).unwrap());
        let link: toml::Value = toml::from_str(
            "delay_ms = 2.0\njitter_ms = 1.0\njitter_dist = \"normal\"\ndrop_prob = 0.01\nstuck_from_s = 9.0\noffset = 0.0\nnoise_std = 0.01\nseed = 7",
        )
        .unwrap();
        let links: toml::value::Table = ["sensors_controller", "controller_actuator", "actuator_plant", "controller_plant"]
            .into_iter()
            .map(|n| (n.to_string(), link.clone()))
            .collect();
        t.insert("links".into(), toml::Value::Table(links));
        let timing: toml::Value = toml::from_str(
            "rt_priority = 80\ncpus = [0]\nmlockall = false\ntimer_slack_ns = 1\nspin_us = 0\noverrun = \"tolerate 3\"\ngrace_cycles = 100\nslow_cycle = 0\nslow_cycle_us = 0",
        )
        .unwrap();
        t.insert("timing".into(), timing);
        t.get_mut("drive").unwrap().as_table_mut().unwrap().insert("initial_speed_mps".into(), toml::Value::Float(8.0));
        doc
    })
}

/// Dotted paths of every value (leaves and tables) of a document.
fn paths(v: &toml::Value, prefix: &str, out: &mut Vec<String>) {
    if let toml::Value::Table(t) = v {
        for (k, v) in t {
            let p = if prefix.is_empty() {
                k.clone()
            } else {
                format!("{prefix}.{k}")
            };
            out.push(p.clone());
            paths(v, &p, out);
        }
    }
}

fn all_paths() -> &'static [String] {
    static P: OnceLock<Vec<String>> = OnceLock::new();
    P.get_or_init(|| {
        let mut v = vec![];
        paths(full_tip_in(), "", &mut v);
        v
    })
}

/// A random TOML value: numbers at the edges, strings, bools, arrays, tables.
fn any_value() -> impl Strategy<Value = toml::Value> {
    let leaf = prop_oneof![
        3 => any_f64().prop_map(toml::Value::Float),
        2 => prop_oneof![any::<i64>(), -10i64..10, Just(i64::MAX), Just(i64::MIN)].prop_map(toml::Value::Integer),
        2 => prop_oneof![
            Just(String::new()), Just("off".to_string()), Just("rigid".to_string()), Just("halt".to_string()),
            Just("tolerate 5".to_string()), Just("tolerate x".to_string()), Just("pulse".to_string()), Just("exponential".to_string()),
            "[a-z \\-_.0-9]{0,12}",
        ].prop_map(toml::Value::String),
        1 => any::<bool>().prop_map(toml::Value::Boolean),
    ];
    leaf.prop_recursive(2, 8, 4, |inner| {
        prop_oneof![
            prop::collection::vec(inner.clone(), 0..4).prop_map(toml::Value::Array),
            prop::collection::btree_map("[a-z_]{1,8}", inner, 0..3)
                .prop_map(|m| toml::Value::Table(m.into_iter().collect())),
        ]
    })
}

#[derive(Debug, Clone)]
enum Mutation {
    Replace(usize, toml::Value),
    Delete(usize),
    /// Add an unknown key next to an existing one.
    Add(usize, String, toml::Value),
}

fn mutation() -> impl Strategy<Value = Mutation> {
    let n = all_paths().len();
    prop_oneof![
        5 => (0..n, any_value()).prop_map(|(i, v)| Mutation::Replace(i, v)),
        2 => (0..n).prop_map(Mutation::Delete),
        1 => (0..n, "[a-z_]{1,10}", any_value()).prop_map(|(i, k, v)| Mutation::Add(i, k, v)),
    ]
}

#[allow(clippy::type_complexity)] // a one-off mutation table
fn apply(doc: &mut toml::Value, m: &Mutation) {
    let (idx, f): (usize, Box<dyn Fn(&mut toml::value::Table, &str)>) = match m {
        Mutation::Replace(i, v) => (
            *i,
            Box::new(move |t: &mut toml::value::Table, k: &str| {
                if t.contains_key(k) {
                    t.insert(k.to_string(), v.clone());
                }
            }),
        ),
        Mutation::Delete(i) => (
            *i,
            Box::new(|t: &mut toml::value::Table, k: &str| {
                t.remove(k);
            }),
        ),
        Mutation::Add(i, key, v) => (
            *i,
            Box::new(move |t: &mut toml::value::Table, _k: &str| {
                t.insert(key.clone(), v.clone());
            }),
        ),
    };
    let path = &all_paths()[idx];
    let parts: Vec<&str> = path.split('.').collect();
    let mut node = doc;
    for p in &parts[..parts.len() - 1] {
        match node.as_table_mut().and_then(|t| t.get_mut(*p)) {
            Some(n) => node = n,
            None => return, // an earlier mutation removed or replaced it
        }
    }
    if let Some(t) = node.as_table_mut() {
        f(t, parts[parts.len() - 1]);
    }
}

/// Byte-level damage to TOML text.
#[derive(Debug, Clone)]
enum TextEdit {
    Delete(usize, usize),
    Insert(usize, String),
    DupLine(usize),
}

fn text_edit() -> impl Strategy<Value = TextEdit> {
    prop_oneof![
        (any::<usize>(), 1usize..20).prop_map(|(a, n)| TextEdit::Delete(a, n)),
        (
            any::<usize>(),
            prop_oneof![
                "[\\[\\]=.\"'#\\n,{}0-9a-z \\-+]{1,6}",
                Just("\u{0}".to_string()),
                Just("é".to_string())
            ]
        )
            .prop_map(|(a, s)| TextEdit::Insert(a, s)),
        any::<usize>().prop_map(TextEdit::DupLine),
    ]
}

fn edit_text(text: &mut String, e: &TextEdit) {
    let snap = |s: &String, mut i: usize| {
        i %= s.len() + 1;
        while !s.is_char_boundary(i) {
            i -= 1;
        }
        i
    };
    match e {
        TextEdit::Delete(a, n) => {
            let a = snap(text, *a);
            let b = snap(text, (a + n).min(text.len()));
            if b > a {
                text.replace_range(a..b, "");
            }
        }
        TextEdit::Insert(a, s) => {
            let a = snap(text, *a);
            text.insert_str(a, s);
        }
        TextEdit::DupLine(a) => {
            let lines: Vec<&str> = text.lines().collect();
            if !lines.is_empty() {
                let l = lines[a % lines.len()].to_string();
                text.push('\n');
                text.push_str(&l);
                text.push('\n');
            }
        }
    }
}

/// What resolve accepts, every loop accepts: each link builds with the
/// capacity the processes and the in-process loop give it.
fn links_build(spec: &RunSpec) -> Result<(), TestCaseError> {
    use hil_core::link::{ActuatorLink, CommandLink, SensorLink};
    let (l, dt) = (&spec.links, spec.params.sim.tick_s);
    let r = [
        SensorLink::new(&l.sensors_controller, dt).err(),
        CommandLink::new(&l.controller_actuator, dt).err(),
        ActuatorLink::new(&l.actuator_plant, dt).err(),
        CommandLink::new(&l.controller_plant, dt).err(),
    ];
    prop_assert!(
        r.iter().all(Option::is_none),
        "resolved, but a link does not build: {:?}",
        r
    );
    Ok(())
}

/// Resolve a scenario file: `Ok`, or a `SpecError` naming the file, a key and a reason.
fn resolve_file(dir: &std::path::Path, text: &str) -> Result<(), TestCaseError> {
    let path = dir.join("fuzz.toml");
    std::fs::write(&path, text).unwrap();
    let p = path.to_str().unwrap();
    match RunSpec::resolve(p, None, &[]) {
        Ok(spec) => {
            // Whatever passed is physically sane.
            prop_assert!(
                spec.params.sim.step_s > 0.0 && spec.params.sim.step_s <= spec.params.sim.tick_s
            );
            prop_assert!(spec.drive.duration_s > 0.0 && spec.drive.duration_s.is_finite());
            prop_assert!(spec.params.vehicle.mass_kg > 0.0);
            links_build(&spec)?;
        }
        Err(e) => {
            prop_assert_eq!(&e.file, p);
            prop_assert!(
                !e.key.is_empty() && !e.reason.is_empty(),
                "error without key or reason: {:?}",
                e
            );
        }
    }
    Ok(())
}

fn scratch() -> &'static tempfile::TempDir {
    static D: OnceLock<tempfile::TempDir> = OnceLock::new();
    D.get_or_init(|| tempfile::tempdir().unwrap())
}

fn thread_dir() -> std::path::PathBuf {
    // One folder per test thread: the proptests below run in parallel.
    let d = scratch().path().join(
        format!("{:?}", std::thread::current().id())
            .replace(|c: char| !c.is_ascii_alphanumeric(), ""),
    );
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Random TOML-ish lines: section headers and keys the rig knows, random
/// values, garbage.
fn tomlish() -> impl Strategy<Value = String> {
    let known: Vec<String> = all_paths().to_vec();
    let line = prop_oneof![
        2 => prop::sample::select(known.clone()).prop_map(|p| {
            let (sec, _) = p.rsplit_once('.').unwrap_or(("", &p));
            if sec.is_empty() { String::new() } else { format!("[{sec}]") }
        }),
        4 => (prop::sample::select(known.iter().map(|p| p.rsplit('.').next().unwrap().to_string()).collect::<Vec<_>>()), any_value())
            .prop_map(|(k, v)| {
                let mut t = toml::value::Table::new();
                t.insert(k, v);
                toml::to_string(&toml::Value::Table(t)).unwrap_or_default()
            }),
        1 => "[a-z_\\[\\]=.\"'# ,{}0-9+\\-]{0,30}",
        1 => Just("[drive]\ngear = 2\nduration_s = 1.0\nengine_torque = [[0.0, 10.0]]".to_string()),
    ];
    prop::collection::vec(line, 0..25).prop_map(|l| l.join("\n"))
}

proptest! {
    #![proptest_config(config())]

    #[test]
    fn random_toml_text_never_panics(text in tomlish()) {
        resolve_file(&thread_dir(), &text)?;
    }

    #[test]
    fn mutated_tip_in_never_panics(muts in prop::collection::vec(mutation(), 1..6), edits in prop::collection::vec(text_edit(), 0..3)) {
        let mut doc = full_tip_in().clone();
        for m in &muts {
            apply(&mut doc, m);
        }
        // Some values (e.g. a table inside an array) cannot be written as TOML: skip those.
        let Ok(mut text) = toml::to_string(&doc) else { return Ok(()) };
        for e in &edits {
            edit_text(&mut text, e);
        }
        resolve_file(&thread_dir(), &text)?;
    }

    #[test]
    fn random_set_overrides_never_panic(
        keys in prop::collection::vec((prop::sample::select(all_paths().to_vec()), any::<bool>()), 1..4),
        vals in prop::collection::vec(prop_oneof![
            any_value().prop_map(|v| v.to_string()),
            "[a-z0-9 .=\\[\\]\"+\\-]{0,12}",
        ], 4),
        controller in prop::option::of(prop_oneof![Just("linear".to_string()), Just("nope".to_string()), "[a-z\"=\\-]{0,8}"]),
    ) {
        let sets: Vec<String> = keys
            .iter()
            .zip(&vals)
            .map(|((k, strip), v)| {
                let k = if *strip { k.strip_prefix("params.").unwrap_or(k) } else { k };
                format!("{k}={v}")
            })
            .collect();
        match RunSpec::resolve("tip-in", controller.as_deref(), &sets) {
            Ok(spec) => links_build(&spec)?,
            Err(e) => prop_assert!(!e.file.is_empty() && !e.key.is_empty() && !e.reason.is_empty(), "{:?}", e),
        }
    }
}

/// The mutation machinery really does reach the validators: the unmutated
/// full document resolves, and single mutations give a mix of Ok and errors.
#[test]
fn full_tip_in_resolves_and_mutations_are_rejected_by_key() {
    let dir = thread_dir();
    let path = dir.join("full.toml");
    std::fs::write(&path, toml::to_string(full_tip_in()).unwrap()).unwrap();
    let spec =
        RunSpec::resolve(path.to_str().unwrap(), None, &[]).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(spec.scenario, "tip-in");
    assert_eq!(spec.links.actuator_plant.delay_ms, Some(2.0));
    let mut doc = full_tip_in().clone();
    doc["params"]["vehicle"]["mass_kg"] = toml::Value::Float(f64::NAN);
    std::fs::write(&path, toml::to_string(&doc).unwrap()).unwrap();
    let e = RunSpec::resolve(path.to_str().unwrap(), None, &[]).unwrap_err();
    assert_eq!(e.key, "params.vehicle.mass_kg", "{e}");
}
