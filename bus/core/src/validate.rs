//! Validation of received messages: every payload's checks ([`Validate`]),
//! the accepted ranges ([`limits`]) and why a message was refused
//! ([`RejectReason`]). Wrong session, NaN/Inf and out-of-range values are
//! rejected, never integrated. Re-exported by [`crate::msg`].

use crate::msg::{
    ActuatorState, ClutchCommand, ControllerState, Header, Percentiles, PlantState, RigControl,
    Sensors, TimingReport, ABI_VERSION,
};
use crate::topology::TaskId;

/// Why a received message was rejected. `Copy` and allocation-free, so it can
/// be produced and counted on the real-time path; `Display` for logs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RejectReason {
    /// The sender speaks another bus ABI version (see [`ABI_VERSION`]).
    AbiVersion { expected: u32, got: u32 },
    /// The message belongs to another rig session (e.g. a stale publisher).
    WrongSession { expected: u64, got: u64 },
    /// A float field is NaN or ±Inf.
    NonFinite { field: &'static str },
    /// A field is outside its physically meaningful range (see [`Validate`]).
    OutOfRange { field: &'static str, value: f64 },
}

impl std::fmt::Display for RejectReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            RejectReason::AbiVersion { expected, got } => {
                write!(f, "bus ABI version {got}, this rig speaks {expected}")
            }
            RejectReason::WrongSession { expected, got } => {
                write!(f, "wrong session: expected {expected}, got {got}")
            }
            RejectReason::NonFinite { field } => write!(f, "{field}: not finite"),
            RejectReason::OutOfRange { field, value } => {
                write!(f, "{field}: out of range ({value})")
            }
        }
    }
}

impl std::error::Error for RejectReason {}

/// Accepted ranges. Wide enough for every scenario the rig can run (and for
/// faults such as offsets), narrow enough to catch garbage and unit mix-ups.
pub mod limits {
    /// Any rotational speed, |ω| [rad/s] (≈ 19 000 rpm).
    pub const MAX_ABS_SPEED_RAD_S: f64 = 2000.0;
    /// Clamp force, both actual and commanded [N]: 0 ..= this.
    pub const MAX_CLAMP_FORCE_N: f64 = 1.0e6;
    /// Any torque, |T| [Nm] (a 1.6 L engine makes ~150 Nm; wheel torques reach ~10× that).
    pub const MAX_ABS_TORQUE_NM: f64 = 1.0e5;
    /// Road gradient, |θ| [rad] (≈ 45°).
    pub const MAX_ABS_GRADIENT_RAD: f64 = 0.8;
    /// Gears.
    pub const GEARS: core::ops::RangeInclusive<u32> = 1..=5;
    /// Vehicle speed, |v| [m/s].
    pub const MAX_ABS_VEHICLE_SPEED_MPS: f64 = 150.0;
    /// Command age reported by the actuator [s] (0 ..= this).
    pub const MAX_COMMAND_AGE_S: f64 = 1.0e6;
    /// Highest controller mode (0 idle, 1 active, 2 handing back).
    pub const MAX_CONTROLLER_MODE: u32 = 3;
}

/// Checks a received payload before it is used.
///
/// Every f64 must be finite; in addition (see [`limits`]):
/// - speeds `|ω| ≤ 2000 rad/s`, vehicle speed `|v| ≤ 150 m/s`;
/// - clamp forces (actual and commanded) in `[0, 1e6] N`;
/// - torques `|T| ≤ 1e5 Nm`; road gradient `|θ| ≤ 0.8 rad`;
/// - gear in `1..=5`; 0/1 flags in `{0, 1}`; controller mode `≤ 2`;
/// - timing percentiles `≥ 0`; `process` a known [`TaskId`].
///
/// Real-time safe: no allocation; stops at the first failing field.
pub trait Validate {
    fn validate(&self, session_id: u64) -> Result<(), RejectReason>;
}

#[inline]
fn finite(field: &'static str, v: f64) -> Result<f64, RejectReason> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(RejectReason::NonFinite { field })
    }
}

#[inline]
fn within(field: &'static str, v: f64, lo: f64, hi: f64) -> Result<(), RejectReason> {
    let v = finite(field, v)?;
    if v < lo || v > hi {
        Err(RejectReason::OutOfRange { field, value: v })
    } else {
        Ok(())
    }
}

#[inline]
fn abs_le(field: &'static str, v: f64, max: f64) -> Result<(), RejectReason> {
    within(field, v, -max, max)
}

#[inline]
fn flag(field: &'static str, v: u32) -> Result<(), RejectReason> {
    if v > 1 {
        Err(RejectReason::OutOfRange {
            field,
            value: v as f64,
        })
    } else {
        Ok(())
    }
}

#[inline]
fn session(expected: u64, got: u64) -> Result<(), RejectReason> {
    if expected == got {
        Ok(())
    } else {
        Err(RejectReason::WrongSession { expected, got })
    }
}

#[inline]
fn abi(got: u32) -> Result<(), RejectReason> {
    if got == ABI_VERSION {
        Ok(())
    } else {
        Err(RejectReason::AbiVersion {
            expected: ABI_VERSION,
            got,
        })
    }
}

impl Validate for Header {
    /// ABI version first (a peer of another ABI may mean anything by the
    /// other fields), then the session.
    fn validate(&self, session_id: u64) -> Result<(), RejectReason> {
        abi(self.abi_version)?;
        session(session_id, self.session_id)
    }
}

impl Validate for Sensors {
    fn validate(&self, session_id: u64) -> Result<(), RejectReason> {
        use limits::*;
        self.header.validate(session_id)?;
        abs_le(
            "engine_speed_rad_s",
            self.engine_speed_rad_s,
            MAX_ABS_SPEED_RAD_S,
        )?;
        abs_le(
            "wheel_speed_rad_s",
            self.wheel_speed_rad_s,
            MAX_ABS_SPEED_RAD_S,
        )?;
        abs_le(
            "vehicle_speed_mps",
            self.vehicle_speed_mps,
            MAX_ABS_VEHICLE_SPEED_MPS,
        )?;
        abs_le(
            "engine_torque_demand_nm",
            self.engine_torque_demand_nm,
            MAX_ABS_TORQUE_NM,
        )?;
        abs_le("engine_torque_nm", self.engine_torque_nm, MAX_ABS_TORQUE_NM)?;
        abs_le(
            "road_gradient_rad",
            self.road_gradient_rad,
            MAX_ABS_GRADIENT_RAD,
        )?;
        if !GEARS.contains(&self.gear) {
            return Err(RejectReason::OutOfRange {
                field: "gear",
                value: self.gear as f64,
            });
        }
        Ok(())
    }
}

/// A plant-state field a plant model may not give (an FMU plant without
/// it): NaN means "not provided" and passes; any other value is checked.
#[inline]
fn unless_missing(
    v: f64,
    check: impl FnOnce(f64) -> Result<(), RejectReason>,
) -> Result<(), RejectReason> {
    if v.is_nan() {
        Ok(())
    } else {
        check(v)
    }
}

impl Validate for PlantState {
    /// Engine, wheel and vehicle speed, engine torque and clamp force are
    /// always given (the sensors and the ECU need them); the other physical
    /// fields may be NaN where the plant's model does not give them.
    fn validate(&self, session_id: u64) -> Result<(), RejectReason> {
        use limits::*;
        self.header.validate(session_id)?;
        for (field, v) in [
            ("engine_speed_rad_s", self.engine_speed_rad_s),
            ("wheel_speed_rad_s", self.wheel_speed_rad_s),
        ] {
            abs_le(field, v, MAX_ABS_SPEED_RAD_S)?;
        }
        for (field, v) in [
            ("clutch_disc_speed_rad_s", self.clutch_disc_speed_rad_s),
            ("clutch_slip_speed_rad_s", self.clutch_slip_speed_rad_s),
            ("transmission_speed_rad_s", self.transmission_speed_rad_s),
        ] {
            unless_missing(v, |v| abs_le(field, v, MAX_ABS_SPEED_RAD_S))?;
        }
        abs_le("engine_torque_nm", self.engine_torque_nm, MAX_ABS_TORQUE_NM)?;
        for (field, v) in [
            ("clutch_friction_torque_nm", self.clutch_friction_torque_nm),
            ("clutch_capacity_nm", self.clutch_capacity_nm),
            ("damper_torque_nm", self.damper_torque_nm),
            ("shaft_torque_nm", self.shaft_torque_nm),
        ] {
            unless_missing(v, |v| abs_le(field, v, MAX_ABS_TORQUE_NM))?;
        }
        within("clamp_force_n", self.clamp_force_n, 0.0, MAX_CLAMP_FORCE_N)?;
        abs_le(
            "vehicle_speed_mps",
            self.vehicle_speed_mps,
            MAX_ABS_VEHICLE_SPEED_MPS,
        )?;
        for (field, v) in [
            ("damper_twist_rad", self.damper_twist_rad),
            ("shaft_twist_rad", self.shaft_twist_rad),
            ("tire_slip", self.tire_slip),
            ("tire_force_n", self.tire_force_n),
            ("vehicle_accel_mps2", self.vehicle_accel_mps2),
            ("vehicle_position_m", self.vehicle_position_m),
            ("clutch_work_j", self.clutch_work_j),
            ("clutch_slip_angle_rad", self.clutch_slip_angle_rad),
        ] {
            unless_missing(v, |v| finite(field, v).map(|_| ()))?;
        }
        flag("clutch_stuck", self.clutch_stuck)?;
        flag("backlash_contact", self.backlash_contact)?;
        flag("actuator_used.valid", self.actuator_used.valid)?;
        flag("command_used.valid", self.command_used.valid)?;
        Ok(())
    }
}

impl Validate for ClutchCommand {
    fn validate(&self, session_id: u64) -> Result<(), RejectReason> {
        use limits::*;
        self.header.validate(session_id)?;
        within(
            "clamp_force_cmd_n",
            self.clamp_force_cmd_n,
            0.0,
            MAX_CLAMP_FORCE_N,
        )?;
        abs_le(
            "engine_torque_limit_nm",
            self.engine_torque_limit_nm,
            MAX_ABS_TORQUE_NM,
        )?;
        flag("engine_limit_active", self.engine_limit_active)?;
        flag("sensors_used.valid", self.sensors_used.valid)?;
        Ok(())
    }
}

impl Validate for ControllerState {
    fn validate(&self, session_id: u64) -> Result<(), RejectReason> {
        use limits::*;
        self.header.validate(session_id)?;
        finite("desired_accel_mps2", self.desired_accel_mps2)?;
        finite("measured_accel_mps2", self.measured_accel_mps2)?;
        finite("gain", self.gain)?;
        abs_le(
            "clutch_torque_limit_nm",
            self.clutch_torque_limit_nm,
            MAX_ABS_TORQUE_NM,
        )?;
        within(
            "clamp_force_cmd_n",
            self.clamp_force_cmd_n,
            0.0,
            MAX_CLAMP_FORCE_N,
        )?;
        abs_le(
            "engine_torque_limit_nm",
            self.engine_torque_limit_nm,
            MAX_ABS_TORQUE_NM,
        )?;
        if self.mode > MAX_CONTROLLER_MODE {
            return Err(RejectReason::OutOfRange {
                field: "mode",
                value: self.mode as f64,
            });
        }
        Ok(())
    }
}

impl Validate for ActuatorState {
    fn validate(&self, session_id: u64) -> Result<(), RejectReason> {
        use limits::*;
        self.header.validate(session_id)?;
        within("clamp_force_n", self.clamp_force_n, 0.0, MAX_CLAMP_FORCE_N)?;
        within(
            "clamp_force_cmd_n",
            self.clamp_force_cmd_n,
            0.0,
            MAX_CLAMP_FORCE_N,
        )?;
        within("command_age_s", self.command_age_s, 0.0, MAX_COMMAND_AGE_S)?;
        flag("failsafe", self.failsafe)?;
        flag("sensors_used.valid", self.sensors_used.valid)?;
        flag("command_used.valid", self.command_used.valid)?;
        Ok(())
    }
}

impl Percentiles {
    fn validate_named(&self, field: &'static str) -> Result<(), RejectReason> {
        for v in [self.min, self.p50, self.p99, self.p999, self.max] {
            within(field, v, 0.0, f64::MAX)?;
        }
        Ok(())
    }
}

impl Validate for TimingReport {
    fn validate(&self, session_id: u64) -> Result<(), RejectReason> {
        self.header.validate(session_id)?;
        if TaskId::from_u32(self.process).is_none() {
            return Err(RejectReason::OutOfRange {
                field: "process",
                value: self.process as f64,
            });
        }
        flag("is_final", self.is_final)?;
        self.wake_late_us.validate_named("wake_late_us")?;
        self.exec_us.validate_named("exec_us")?;
        self.period_jitter_us.validate_named("period_jitter_us")?;
        self.e2e_latency_us.validate_named("e2e_latency_us")?;
        Ok(())
    }
}

impl Validate for RigControl {
    fn validate(&self, session_id: u64) -> Result<(), RejectReason> {
        abi(self.abi_version)?;
        session(session_id, self.session_id)?;
        flag("stop", self.stop)?;
        Ok(())
    }
}
