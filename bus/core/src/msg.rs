//! Message payloads exchanged over iceoryx2.
//!
//! Every payload is `#[repr(C)]`, fixed-size and `Copy`, defined only here so all
//! processes agree on name, size and alignment (iceoryx2 checks all three).
//! Every payload starts with a [`Header`]: the rig session it belongs to, the
//! tick and simulated time of the plant sample it derives from, and the
//! monotonic timestamp of that plant sample, so end-to-end latency can be
//! measured anywhere downstream.
//!
//! Units are SI and in the field names (`_rad_s`, `_nm`, `_n`, `_mps2`, `_ns`).
//!
//! # The ABI
//! These structs are the bus ABI an external ECU or actuator speaks
//! (`docs/bus.md`; the C header `bus/include/clutch_hil_bus.h` is checked
//! against them field by field by `bus/tests/abi.rs`). Each has an explicit,
//! stable iceoryx2 type name (`clutch_hil::<Struct>`, see [`TYPE_NAMES`]),
//! independent of the Rust module path, so a C/C++/Python peer can declare the
//! same name. iceoryx2 refuses a peer whose name, size or alignment differs
//! when it opens the service; [`ABI_VERSION`] in every header (and in
//! [`RigControl`]) catches the rest: a message of another ABI version is
//! rejected ([`RejectReason::AbiVersion`]) and counted, never used.

// The zero-copy marker (iceoryx2's `ZeroCopySend` with an explicit type
// name) only where the transport is built: `hil-bus` turns on the
// `zero-copy` feature; the model crates build without iceoryx2.
#[cfg(feature = "zero-copy")]
use iceoryx2_bb_derive_macros::ZeroCopySend;
#[cfg(feature = "zero-copy")]
use iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend;

/// Version of the bus ABI: bump on any change of a payload's layout, units or
/// meaning. Every payload carries it (first field of [`Header`],
/// [`RigControl::abi_version`]); receivers reject other versions.
pub const ABI_VERSION: u32 = 2;

/// The iceoryx2 type name of every payload, as an external peer must declare it.
pub const TYPE_NAMES: [(&str, &str); 8] = [
    ("Header", "clutch_hil::Header"),
    ("Sensors", "clutch_hil::Sensors"),
    ("PlantState", "clutch_hil::PlantState"),
    ("ClutchCommand", "clutch_hil::ClutchCommand"),
    ("ControllerState", "clutch_hil::ControllerState"),
    ("ActuatorState", "clutch_hil::ActuatorState"),
    ("TimingReport", "clutch_hil::TimingReport"),
    ("RigControl", "clutch_hil::RigControl"),
];

/// Common header of every payload (except [`RigControl`]).
#[derive(Debug, Clone, Copy, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
#[cfg_attr(
    feature = "zero-copy",
    derive(ZeroCopySend),
    type_name("clutch_hil::Header")
)]
#[repr(C)]
pub struct Header {
    /// Bus ABI version of the sender ([`ABI_VERSION`]); other versions are rejected.
    pub abi_version: u32,
    /// The sender's own count of messages it sent on this topic before this
    /// one (0, 1, 2, …, wrapping at 2^32; set by the runner's publisher at
    /// send time; an external sender may leave it 0). A gap is a lost
    /// sample, a step back a restarted sender. With `sent_ns` it puts every
    /// sample on its producer's own clock, whatever plant tick it answers.
    pub seq: u32,
    /// Rig session id; messages from another session are rejected.
    pub session_id: u64,
    /// The sender's tick (in plant ticks, 1 ms): the plant's own tick count;
    /// the actuator's own tick (its cycle × period: in realtime the wall
    /// tick, which may run ahead of a lagging plant); the ECU's: the tick of
    /// the sensor sample it answered. Which input sample a step used is in
    /// its [`Consumed`] fields.
    pub tick: u64,
    /// Simulated time of that sample [ns] (= tick * plant period).
    pub sim_time_ns: u64,
    /// CLOCK_MONOTONIC time at which the plant published that sample [ns].
    pub plant_stamp_ns: u64,
    /// CLOCK_MONOTONIC time at which this message was published [ns].
    pub sent_ns: u64,
}

/// What an ECU can see: published by the plant each tick (1 kHz).
#[derive(Debug, Clone, Copy, Default, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
#[cfg_attr(
    feature = "zero-copy",
    derive(ZeroCopySend),
    type_name("clutch_hil::Sensors")
)]
#[repr(C)]
pub struct Sensors {
    pub header: Header,
    /// Engine (flywheel) speed sensor [rad/s].
    pub engine_speed_rad_s: f64,
    /// Driven-wheel speed sensor [rad/s].
    pub wheel_speed_rad_s: f64,
    /// Vehicle speed from the undriven wheels' speed sensors [m/s].
    pub vehicle_speed_mps: f64,
    /// Driver's engine-torque demand (pedal map) [Nm].
    pub engine_torque_demand_nm: f64,
    /// Engine torque actually delivered (engine ECU estimate) [Nm].
    pub engine_torque_nm: f64,
    /// Road-gradient sensor [rad].
    pub road_gradient_rad: f64,
    /// Engaged gear (1..=5).
    pub gear: u32,
    pub _pad: u32,
}

/// One entry of the consumption map: the producer sample a step used, named
/// by that sample's header `seq` and `tick`. The pair names a sample even
/// across a producer restart (a restarted sender numbers from 0 again, but at
/// later ticks). Written by the consuming task from its typed inputs, so every
/// mode records it; `rig replay` feeds each step exactly these samples again.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, bytemuck::Pod, bytemuck::Zeroable)]
#[cfg_attr(
    feature = "zero-copy",
    derive(ZeroCopySend),
    type_name("clutch_hil::Consumed")
)]
#[repr(C)]
pub struct Consumed {
    /// The producer sample's `header.tick`.
    pub tick: u64,
    /// The producer sample's `header.seq`.
    pub seq: u32,
    /// 1: a sample is in use; 0: none yet (then `tick` and `seq` are 0).
    pub valid: u32,
}

impl Consumed {
    /// The sample with this header.
    #[inline]
    pub fn of(h: &Header) -> Self {
        Consumed {
            tick: h.tick,
            seq: h.seq,
            valid: 1,
        }
    }
    /// `Some((seq, tick))` when a sample is in use.
    #[inline]
    pub fn key(&self) -> Option<(u32, u64)> {
        (self.valid == 1).then_some((self.seq, self.tick))
    }
}

/// Full plant state (truth), published each tick for logging only.
#[derive(Debug, Clone, Copy, Default, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
#[cfg_attr(
    feature = "zero-copy",
    derive(ZeroCopySend),
    type_name("clutch_hil::PlantState")
)]
#[repr(C)]
pub struct PlantState {
    pub header: Header,
    pub engine_torque_nm: f64,
    pub engine_speed_rad_s: f64,
    pub clutch_disc_speed_rad_s: f64,
    pub clutch_slip_speed_rad_s: f64,
    pub clutch_friction_torque_nm: f64,
    pub clutch_capacity_nm: f64,
    pub clamp_force_n: f64,
    pub damper_twist_rad: f64,
    pub damper_torque_nm: f64,
    pub transmission_speed_rad_s: f64,
    pub shaft_twist_rad: f64,
    pub shaft_torque_nm: f64,
    pub wheel_speed_rad_s: f64,
    pub tire_slip: f64,
    pub tire_force_n: f64,
    pub vehicle_speed_mps: f64,
    pub vehicle_accel_mps2: f64,
    pub vehicle_position_m: f64,
    pub clutch_work_j: f64,
    pub clutch_slip_angle_rad: f64,
    /// 1 while the clutch sticks, 0 while it slips.
    pub clutch_stuck: u32,
    /// 1 while the driveshaft backlash is in contact.
    pub backlash_contact: u32,
    /// 1 if the plant's previous cycle missed its deadline (marked in the trace).
    pub overrun: u32,
    pub _pad: u32,
    /// The actuator sample whose clamp force applies over this tick.
    pub actuator_used: Consumed,
    /// The ECU command whose engine-torque limit applies over this tick.
    pub command_used: Consumed,
}

/// The controller's command: clamp force to the actuator, and (for the
/// engine-side baseline only) an engine-torque limit to the plant's engine.
#[derive(Debug, Clone, Copy, Default, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
#[cfg_attr(
    feature = "zero-copy",
    derive(ZeroCopySend),
    type_name("clutch_hil::ClutchCommand")
)]
#[repr(C)]
pub struct ClutchCommand {
    pub header: Header,
    /// Demanded clamp force [N].
    pub clamp_force_cmd_n: f64,
    /// Engine-torque limit [Nm]; only applied when `engine_limit_active` is 1.
    pub engine_torque_limit_nm: f64,
    pub engine_limit_active: u32,
    pub _pad: u32,
    /// The sensor sample this step used (`valid` 0 for a hold command).
    pub sensors_used: Consumed,
}

/// Controller internals, for logging.
#[derive(Debug, Clone, Copy, Default, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
#[cfg_attr(
    feature = "zero-copy",
    derive(ZeroCopySend),
    type_name("clutch_hil::ControllerState")
)]
#[repr(C)]
pub struct ControllerState {
    pub header: Header,
    /// Desired vehicle acceleration (eq. 41 × r_w) [m/s²].
    pub desired_accel_mps2: f64,
    /// Vehicle acceleration estimated from the wheel-speed sensor [m/s²].
    pub measured_accel_mps2: f64,
    /// Controller gain currently in use (I-type controllers) [Nm per rad/s²].
    pub gain: f64,
    /// Clutch torque limit the controller asks for [Nm].
    pub clutch_torque_limit_nm: f64,
    /// Clamp force commanded [N].
    pub clamp_force_cmd_n: f64,
    /// Engine-torque limit commanded [Nm] (engine-side baseline), else NaN-free 0.
    pub engine_torque_limit_nm: f64,
    /// 0 idle, 1 active (transient), 2 handing back to nominal, 3 hand-back
    /// timed out (ramping to nominal with the clutch still slipping).
    pub mode: u32,
    /// 1 if the controller's previous cycle missed its deadline.
    pub overrun: u32,
    /// Plant tick of the sensor sample this step used.
    pub sensor_tick: u64,
    /// Sensor samples seen again (same stamp) so far: held, not differentiated.
    pub repeated_samples: u32,
    /// Sensor samples that came more than 1.5 ECU periods after the previous one, so far.
    pub late_samples: u32,
}

/// Actuator state, published each tick (1 kHz); the plant applies `clamp_force_n`.
#[derive(Debug, Clone, Copy, Default, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
#[cfg_attr(
    feature = "zero-copy",
    derive(ZeroCopySend),
    type_name("clutch_hil::ActuatorState")
)]
#[repr(C)]
pub struct ActuatorState {
    pub header: Header,
    /// Actual clamp force [N].
    pub clamp_force_n: f64,
    /// Last command received [N].
    pub clamp_force_cmd_n: f64,
    /// Age of the last command [s].
    pub command_age_s: f64,
    /// Plant stamp of the sensor sample behind the command in effect [ns]
    /// (0 before the first command): the sensor-to-actuation latency origin.
    pub command_stamp_ns: u64,
    /// 1 while in watchdog fail-safe.
    pub failsafe: u32,
    /// 1 if the actuator's previous cycle missed its deadline.
    pub overrun: u32,
    /// The newest sensor sample seen at this step (the plant tick it answers).
    pub sensors_used: Consumed,
    /// The ECU command in effect at this step.
    pub command_used: Consumed,
}

/// min/p50/p99/p99.9/max of one HDR histogram, in microseconds.
#[derive(
    Debug,
    Clone,
    Copy,
    Default,
    PartialEq,
    bytemuck::Pod,
    bytemuck::Zeroable,
    serde::Serialize,
    serde::Deserialize,
)]
#[cfg_attr(
    feature = "zero-copy",
    derive(ZeroCopySend),
    type_name("clutch_hil::Percentiles")
)]
#[repr(C)]
pub struct Percentiles {
    pub min: f64,
    pub p50: f64,
    pub p99: f64,
    pub p999: f64,
    pub max: f64,
}

/// Timing statistics of one process loop, published about once per second
/// and once more at the end of the run.
#[derive(Debug, Clone, Copy, Default, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
#[cfg_attr(
    feature = "zero-copy",
    derive(ZeroCopySend),
    type_name("clutch_hil::TimingReport")
)]
#[repr(C)]
pub struct TimingReport {
    pub header: Header,
    /// Which process: see [`crate::topology::TaskId`].
    pub process: u32,
    /// 1 in the final report of the run.
    pub is_final: u32,
    pub cycles: u64,
    pub deadline_misses: u64,
    pub max_consecutive_misses: u64,
    /// Messages rejected (NaN/Inf/out of range/wrong session).
    pub rejected_messages: u64,
    /// Sends and lockstep notifications that failed.
    pub send_failures: u64,
    /// Receives that failed.
    pub receive_failures: u64,
    /// Heap allocations counted inside steady-state cycles (needs the counting allocator).
    pub cycle_allocations: u64,
    pub wake_late_us: Percentiles,
    pub exec_us: Percentiles,
    pub period_jitter_us: Percentiles,
    /// Sensor-to-actuation latency seen by this process [µs] (plant: plant sample → clamp force applied).
    pub e2e_latency_us: Percentiles,
}

/// Rig control, published by the orchestrator.
///
/// Before the start the rig publishes it with `start_mono_ns = 0`: that
/// announces the session id to processes that were not given it (an external
/// ECU); history 1 hands it to late subscribers.
#[derive(Debug, Clone, Copy, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
#[cfg_attr(
    feature = "zero-copy",
    derive(ZeroCopySend),
    type_name("clutch_hil::RigControl")
)]
#[repr(C)]
pub struct RigControl {
    pub session_id: u64,
    /// CLOCK_MONOTONIC start time every realtime loop aligns its tick 0 to [ns]; 0 = not started yet.
    pub start_mono_ns: u64,
    /// 1: stop now.
    pub stop: u32,
    /// Bus ABI version of the rig ([`ABI_VERSION`]).
    pub abi_version: u32,
}

impl Default for Header {
    fn default() -> Self {
        Header {
            abi_version: ABI_VERSION,
            seq: 0,
            session_id: 0,
            tick: 0,
            sim_time_ns: 0,
            plant_stamp_ns: 0,
            sent_ns: 0,
        }
    }
}

impl Default for RigControl {
    fn default() -> Self {
        RigControl {
            session_id: 0,
            start_mono_ns: 0,
            stop: 0,
            abi_version: ABI_VERSION,
        }
    }
}

impl RigControl {
    /// A control message of `session` speaking this crate's ABI.
    pub fn new(session_id: u64, start_mono_ns: u64, stop: bool) -> Self {
        RigControl {
            session_id,
            start_mono_ns,
            stop: stop as u32,
            abi_version: ABI_VERSION,
        }
    }
}

/// Messages that carry a [`Header`] (every data topic).
pub trait HasHeader {
    fn header(&self) -> &Header;
    fn header_mut(&mut self) -> &mut Header;
}

macro_rules! has_header {
    ($($t:ty),*) => {$(
        impl HasHeader for $t {
            #[inline]
            fn header(&self) -> &Header {
                &self.header
            }
            #[inline]
            fn header_mut(&mut self) -> &mut Header {
                &mut self.header
            }
        }
    )*};
}
has_header!(
    Sensors,
    PlantState,
    ActuatorState,
    ClutchCommand,
    ControllerState,
    TimingReport
);

impl Header {
    /// Sensor-to-here latency: `now − plant_stamp_ns` [ns] (0 if the stamp is
    /// in the future, e.g. an unset header). Real-time safe.
    #[inline]
    pub fn age_ns(&self, now_ns: u64) -> u64 {
        now_ns.saturating_sub(self.plant_stamp_ns)
    }
}

// Validation of received messages: `validate.rs`, re-exported here.
pub use crate::validate::{limits, RejectReason, Validate};

#[cfg(test)]
mod tests {
    use super::*;

    const S: u64 = 42;

    fn hdr() -> Header {
        Header {
            session_id: S,
            tick: 10,
            sim_time_ns: 10_000_000,
            plant_stamp_ns: 5,
            sent_ns: 6,
            ..Default::default()
        }
    }

    fn sensors() -> Sensors {
        Sensors {
            header: hdr(),
            engine_speed_rad_s: 200.0,
            wheel_speed_rad_s: 25.0,
            vehicle_speed_mps: 8.0,
            engine_torque_demand_nm: 90.0,
            engine_torque_nm: -40.0,
            road_gradient_rad: 0.0,
            gear: 2,
            _pad: 0,
        }
    }

    #[test]
    fn valid_messages_pass() {
        assert_eq!(sensors().validate(S), Ok(()));
        assert_eq!(
            PlantState {
                header: hdr(),
                clamp_force_n: 4000.0,
                clutch_stuck: 1,
                ..Default::default()
            }
            .validate(S),
            Ok(())
        );
        assert_eq!(
            ClutchCommand {
                header: hdr(),
                clamp_force_cmd_n: 4000.0,
                ..Default::default()
            }
            .validate(S),
            Ok(())
        );
        assert_eq!(
            ControllerState {
                header: hdr(),
                mode: 2,
                ..Default::default()
            }
            .validate(S),
            Ok(())
        );
        assert_eq!(
            ActuatorState {
                header: hdr(),
                failsafe: 1,
                ..Default::default()
            }
            .validate(S),
            Ok(())
        );
        assert_eq!(
            TimingReport {
                header: hdr(),
                process: 2,
                ..Default::default()
            }
            .validate(S),
            Ok(())
        );
        assert_eq!(RigControl::new(S, 1, true).validate(S), Ok(()));
    }

    #[test]
    fn wrong_session_is_rejected_everywhere() {
        let bad = S + 1;
        let want = Err(RejectReason::WrongSession {
            expected: bad,
            got: S,
        });
        assert_eq!(sensors().validate(bad), want);
        assert_eq!(
            PlantState {
                header: hdr(),
                ..Default::default()
            }
            .validate(bad),
            want
        );
        assert_eq!(
            ClutchCommand {
                header: hdr(),
                ..Default::default()
            }
            .validate(bad),
            want
        );
        assert_eq!(
            ControllerState {
                header: hdr(),
                ..Default::default()
            }
            .validate(bad),
            want
        );
        assert_eq!(
            ActuatorState {
                header: hdr(),
                ..Default::default()
            }
            .validate(bad),
            want
        );
        assert_eq!(
            TimingReport {
                header: hdr(),
                ..Default::default()
            }
            .validate(bad),
            want
        );
        assert_eq!(
            RigControl {
                session_id: S,
                ..Default::default()
            }
            .validate(bad),
            want
        );
    }

    #[test]
    fn nan_and_inf_are_rejected_naming_the_field() {
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            let mut s = sensors();
            s.wheel_speed_rad_s = bad;
            assert_eq!(
                s.validate(S),
                Err(RejectReason::NonFinite {
                    field: "wheel_speed_rad_s"
                })
            );

            let mut p = PlantState {
                header: hdr(),
                ..Default::default()
            };
            p.engine_speed_rad_s = bad;
            assert_eq!(
                p.validate(S),
                Err(RejectReason::NonFinite {
                    field: "engine_speed_rad_s"
                })
            );
            // A field a plant model may not give: NaN is "not provided",
            // an infinity still garbage.
            let mut p = PlantState {
                header: hdr(),
                ..Default::default()
            };
            p.vehicle_accel_mps2 = bad;
            if bad.is_nan() {
                assert_eq!(p.validate(S), Ok(()));
            } else {
                assert_eq!(
                    p.validate(S),
                    Err(RejectReason::NonFinite {
                        field: "vehicle_accel_mps2"
                    })
                );
            }

            let c = ClutchCommand {
                header: hdr(),
                clamp_force_cmd_n: bad,
                ..Default::default()
            };
            assert_eq!(
                c.validate(S),
                Err(RejectReason::NonFinite {
                    field: "clamp_force_cmd_n"
                })
            );

            let c = ControllerState {
                header: hdr(),
                gain: bad,
                ..Default::default()
            };
            assert_eq!(
                c.validate(S),
                Err(RejectReason::NonFinite { field: "gain" })
            );

            let a = ActuatorState {
                header: hdr(),
                clamp_force_n: bad,
                ..Default::default()
            };
            assert_eq!(
                a.validate(S),
                Err(RejectReason::NonFinite {
                    field: "clamp_force_n"
                })
            );

            let mut t = TimingReport {
                header: hdr(),
                ..Default::default()
            };
            t.exec_us.p99 = bad;
            assert_eq!(
                t.validate(S),
                Err(RejectReason::NonFinite { field: "exec_us" })
            );
        }
    }

    #[test]
    fn out_of_range_values_are_rejected() {
        let mut s = sensors();
        s.gear = 0;
        assert!(matches!(
            s.validate(S),
            Err(RejectReason::OutOfRange { field: "gear", .. })
        ));
        s.gear = 6;
        assert!(s.validate(S).is_err());
        let mut s = sensors();
        s.engine_speed_rad_s = -2000.1;
        assert!(matches!(
            s.validate(S),
            Err(RejectReason::OutOfRange {
                field: "engine_speed_rad_s",
                ..
            })
        ));

        let c = |n| ClutchCommand {
            header: hdr(),
            clamp_force_cmd_n: n,
            ..Default::default()
        };
        assert!(c(-1.0).validate(S).is_err(), "negative clamp force");
        assert!(c(1.0e6 + 1.0).validate(S).is_err());
        assert!(c(1.0e6).validate(S).is_ok());
        assert!(c(0.0).validate(S).is_ok());
        let mut cmd = c(10.0);
        cmd.engine_limit_active = 2;
        assert!(matches!(
            cmd.validate(S),
            Err(RejectReason::OutOfRange {
                field: "engine_limit_active",
                ..
            })
        ));

        let a = ActuatorState {
            header: hdr(),
            command_age_s: -0.1,
            ..Default::default()
        };
        assert!(matches!(
            a.validate(S),
            Err(RejectReason::OutOfRange {
                field: "command_age_s",
                ..
            })
        ));
        let p = PlantState {
            header: hdr(),
            clutch_stuck: 7,
            ..Default::default()
        };
        assert!(p.validate(S).is_err());
        let m = ControllerState {
            header: hdr(),
            mode: 4,
            ..Default::default()
        };
        assert!(m.validate(S).is_err());
        let t = TimingReport {
            header: hdr(),
            process: 9,
            ..Default::default()
        };
        assert!(matches!(
            t.validate(S),
            Err(RejectReason::OutOfRange {
                field: "process",
                ..
            })
        ));
        let mut t = TimingReport {
            header: hdr(),
            ..Default::default()
        };
        t.wake_late_us.min = -1.0;
        assert!(t.validate(S).is_err());
    }

    #[test]
    fn another_abi_version_is_rejected_before_anything_else() {
        let want = Err(RejectReason::AbiVersion {
            expected: ABI_VERSION,
            got: ABI_VERSION + 1,
        });
        let mut h = hdr();
        h.abi_version = ABI_VERSION + 1;
        // checked before the session: wrong session too, still an ABI reject
        assert_eq!(h.validate(S + 1), want);
        let mut s = sensors();
        s.header = h;
        assert_eq!(s.validate(S), want);
        assert_eq!(
            ClutchCommand {
                header: h,
                ..Default::default()
            }
            .validate(S),
            want
        );
        assert_eq!(
            ActuatorState {
                header: h,
                ..Default::default()
            }
            .validate(S),
            want
        );
        assert_eq!(
            TimingReport {
                header: h,
                ..Default::default()
            }
            .validate(S),
            want
        );
        let c = RigControl {
            abi_version: 0,
            ..RigControl::new(S, 1, false)
        };
        assert_eq!(
            c.validate(S),
            Err(RejectReason::AbiVersion {
                expected: ABI_VERSION,
                got: 0
            })
        );
        // a zeroed header (a peer that forgot the field) is refused too
        let zeroed = Header {
            abi_version: 0,
            ..hdr()
        };
        assert!(matches!(
            zeroed.validate(S),
            Err(RejectReason::AbiVersion { got: 0, .. })
        ));
        assert_eq!(
            RejectReason::AbiVersion {
                expected: 1,
                got: 7
            }
            .to_string(),
            "bus ABI version 7, this rig speaks 1"
        );
    }

    #[test]
    fn defaults_carry_the_abi_version() {
        assert_eq!(Header::default().abi_version, ABI_VERSION);
        assert_eq!(Sensors::default().header.abi_version, ABI_VERSION);
        assert_eq!(RigControl::default().abi_version, ABI_VERSION);
    }

    #[cfg(feature = "zero-copy")]
    #[test]
    fn type_names_are_explicit_and_stable() {
        use iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend;
        // SAFETY: type_name() only returns a &'static str.
        let got = unsafe {
            [
                Header::type_name(),
                Sensors::type_name(),
                PlantState::type_name(),
                ClutchCommand::type_name(),
                ControllerState::type_name(),
                ActuatorState::type_name(),
                TimingReport::type_name(),
                RigControl::type_name(),
            ]
        };
        for ((name, want), got) in TYPE_NAMES.iter().zip(got) {
            assert_eq!(got, *want, "{name}");
            assert!(
                !got.contains("hil_bus"),
                "{name}: a Rust module path leaked into the type name"
            );
        }
    }

    #[test]
    fn reasons_display_as_one_line() {
        let r = RejectReason::OutOfRange {
            field: "gear",
            value: 9.0,
        };
        assert_eq!(r.to_string(), "gear: out of range (9)");
        assert_eq!(
            RejectReason::WrongSession {
                expected: 1,
                got: 2
            }
            .to_string(),
            "wrong session: expected 1, got 2"
        );
    }

    #[test]
    fn validation_does_not_allocate() {
        let before = crate::alloc_count::thread_allocations();
        let mut s = sensors();
        for i in 0..1000 {
            s.wheel_speed_rad_s = if i % 3 == 0 { f64::NAN } else { i as f64 };
            std::hint::black_box(s.validate(S).is_ok());
            std::hint::black_box(s.validate(S + 1).is_ok());
        }
        assert_eq!(crate::alloc_count::thread_allocations(), before);
    }

    #[test]
    fn header_age() {
        let h = Header {
            plant_stamp_ns: 1000,
            ..Default::default()
        };
        assert_eq!(h.age_ns(1500), 500);
        assert_eq!(h.age_ns(10), 0);
    }
}
