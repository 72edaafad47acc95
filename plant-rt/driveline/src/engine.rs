//! The engine's torque envelope: what the 1.6 L engine can deliver at a given
//! speed, whatever the driver (or a controller) asks for.
//!
//! Three physical limits, all from [`EngineParams`]:
//! - the **full-load curve** (maximum torque, falling with speed above the
//!   torque peak) and the **motoring curve** (closed-throttle friction and
//!   pumping torque, the most negative torque the engine produces);
//! - the **rev limiter**: fuel cut above `rev_limit_rpm`, faded in over
//!   `rev_limit_band_rpm` so the torque is continuous in speed (a hard cut
//!   would chatter at the tick rate);
//! - the **idle governor**: below `idle_speed_rpm` the engine ECU adds torque
//!   (proportional to the speed error) so the engine does not stall.
//!
//! Pure and allocation-free: the curves are read, never built, per call.

use crate::params::{EngineParams, Switch};

const RPM_TO_RAD_S: f64 = std::f64::consts::PI / 30.0;

/// Which limit shaped the delivered torque.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EngineLimit {
    None,
    FullLoad,
    Motoring,
    RevLimiter,
    IdleGovernor,
}

/// The envelope applied to a torque request at one engine speed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DeliveredTorque {
    pub torque_nm: f64,
    pub limit: EngineLimit,
}

/// Piecewise-linear interpolation in a table of `[rpm, Nm]` points sorted by
/// rpm, held constant outside it.
fn interpolate(table: &[[f64; 2]], rpm: f64) -> f64 {
    let (first, last) = (table[0], table[table.len() - 1]);
    if rpm <= first[0] {
        return first[1];
    }
    if rpm >= last[0] {
        return last[1];
    }
    for w in table.windows(2) {
        let ([x0, y0], [x1, y1]) = (w[0], w[1]);
        if rpm <= x1 {
            return y0 + (y1 - y0) * (rpm - x0) / (x1 - x0);
        }
    }
    last[1]
}

/// Full-load torque at `speed_rad_s` [Nm].
pub fn full_load_torque_nm(p: &EngineParams, speed_rad_s: f64) -> f64 {
    interpolate(&p.full_load_torque_nm, speed_rad_s / RPM_TO_RAD_S)
}

/// Motoring (closed-throttle) torque at `speed_rad_s` [Nm], ≤ 0.
pub fn motoring_torque_nm(p: &EngineParams, speed_rad_s: f64) -> f64 {
    interpolate(&p.motoring_torque_nm, speed_rad_s / RPM_TO_RAD_S)
}

/// Rev-limiter speed [rad/s].
pub fn rev_limit_rad_s(p: &EngineParams) -> f64 {
    p.rev_limit_rpm * RPM_TO_RAD_S
}

/// Speed from which the fuel cut fades in [rad/s].
pub fn fuel_cut_from_rad_s(p: &EngineParams) -> f64 {
    (p.rev_limit_rpm - p.rev_limit_band_rpm) * RPM_TO_RAD_S
}

/// The torque the engine delivers for `request_nm` at `speed_rad_s`.
pub fn delivered_torque(p: &EngineParams, request_nm: f64, speed_rad_s: f64) -> DeliveredTorque {
    if p.envelope == Switch::Off {
        return DeliveredTorque {
            torque_nm: request_nm,
            limit: EngineLimit::None,
        };
    }
    let rpm = speed_rad_s / RPM_TO_RAD_S;
    let max = interpolate(&p.full_load_torque_nm, rpm);
    let min = interpolate(&p.motoring_torque_nm, rpm);
    let mut torque = request_nm;
    let mut limit = EngineLimit::None;
    // Idle governor: never let the engine fall below idle for want of torque.
    let idle_error_rad_s = (p.idle_speed_rpm - rpm) * RPM_TO_RAD_S;
    if idle_error_rad_s > 0.0 {
        let governor = p.idle_governor_gain_nm_per_rad_s * idle_error_rad_s;
        if governor > torque {
            torque = governor;
            limit = EngineLimit::IdleGovernor;
        }
    }
    if torque > max {
        torque = max;
        limit = EngineLimit::FullLoad;
    } else if torque < min {
        torque = min;
        limit = EngineLimit::Motoring;
    }
    // Fuel cut, faded in over the band below the limit.
    let cut_from = p.rev_limit_rpm - p.rev_limit_band_rpm;
    if rpm > cut_from && torque > min {
        let f = ((rpm - cut_from) / p.rev_limit_band_rpm).min(1.0);
        torque = torque * (1.0 - f) + min * f;
        limit = EngineLimit::RevLimiter;
    }
    DeliveredTorque {
        torque_nm: torque,
        limit,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::DrivelineParams;

    fn engine() -> EngineParams {
        DrivelineParams::default().engine
    }

    #[test]
    fn inside_the_envelope_the_request_is_delivered_unchanged() {
        let p = engine();
        let d = delivered_torque(&p, 90.0, 2600.0 * RPM_TO_RAD_S);
        assert_eq!(
            d,
            DeliveredTorque {
                torque_nm: 90.0,
                limit: EngineLimit::None
            }
        );
    }

    #[test]
    fn full_load_caps_the_request_and_falls_with_speed_above_the_peak() {
        let p = engine();
        let at = |rpm: f64| delivered_torque(&p, 500.0, rpm * RPM_TO_RAD_S);
        assert_eq!(
            at(3800.0).torque_nm,
            148.0,
            "EA113 1.6 8V: 148 Nm at 3800 rpm"
        );
        assert_eq!(at(3800.0).limit, EngineLimit::FullLoad);
        // 75 kW at 5600 rpm.
        let power_kw = at(5600.0).torque_nm * 5600.0 * RPM_TO_RAD_S / 1000.0;
        assert!((power_kw - 75.0).abs() < 1.0, "{power_kw} kW");
        assert!(at(5600.0).torque_nm < at(4500.0).torque_nm);
    }

    #[test]
    fn the_rev_limiter_cuts_to_motoring_torque() {
        let p = engine();
        let at_limit = delivered_torque(&p, 500.0, p.rev_limit_rpm * RPM_TO_RAD_S);
        assert_eq!(at_limit.limit, EngineLimit::RevLimiter);
        assert!((at_limit.torque_nm - motoring_torque_nm(&p, rev_limit_rad_s(&p))).abs() < 1e-9);
        assert!(at_limit.torque_nm < 0.0);
        // Continuous through the band (no step the integrator would chatter on).
        let mut prev =
            delivered_torque(&p, 500.0, (p.rev_limit_rpm - 200.0) * RPM_TO_RAD_S).torque_nm;
        for i in 1..=300 {
            let rpm = p.rev_limit_rpm - 200.0 + i as f64;
            let t = delivered_torque(&p, 500.0, rpm * RPM_TO_RAD_S).torque_nm;
            assert!(
                (t - prev).abs() < 3.0,
                "step of {} Nm at {rpm} rpm",
                t - prev
            );
            prev = t;
        }
    }

    #[test]
    fn the_idle_governor_holds_the_engine_up_and_motoring_bounds_the_overrun() {
        let p = engine();
        let low = delivered_torque(&p, 0.0, 0.5 * p.idle_speed_rpm * RPM_TO_RAD_S);
        assert_eq!(low.limit, EngineLimit::IdleGovernor);
        assert!(low.torque_nm > 0.0);
        let overrun = delivered_torque(&p, -500.0, 3000.0 * RPM_TO_RAD_S);
        assert_eq!(overrun.limit, EngineLimit::Motoring);
        assert_eq!(
            overrun.torque_nm,
            motoring_torque_nm(&p, 3000.0 * RPM_TO_RAD_S)
        );
    }

    #[test]
    fn switched_off_the_envelope_passes_everything() {
        let mut p = engine();
        p.envelope = Switch::Off;
        assert_eq!(
            delivered_torque(&p, 900.0, 9000.0 * RPM_TO_RAD_S).torque_nm,
            900.0
        );
    }
}
