//! Demands the engine cannot deliver: where the torque envelope (full-load
//! or motoring curve) caps the scenario's torque demand, for how long and by
//! how much. Pure: recorded demand and engine speed in, a finding out.
//!
//! The envelope is re-applied to the recorded demand at the recorded engine
//! speed (what the plant did at the start of each tick), so an ECU's own
//! engine-torque limit (`engine-shaping`) is never mistaken for the engine's.
//! The rev limiter has its own warning and the idle governor adds torque
//! rather than refusing it; neither is reported here.

use plant_rt::engine::{delivered_torque, EngineLimit};
use plant_rt::params::{EngineParams, Switch};

/// A demand counts as capped when the envelope takes more than this off it [Nm].
pub const CAP_TOLERANCE_NM: f64 = 0.5;

/// One limit that capped the demand.
#[derive(Debug, Clone, PartialEq)]
pub struct Capped {
    /// "full-load" or "motoring".
    pub limit: &'static str,
    /// First capped tick [s].
    pub from_s: f64,
    /// Ticks capped, times the tick [s].
    pub duration_s: f64,
    /// At the largest shortfall: what was demanded and what the engine gave [Nm],
    /// at which engine speed [rpm].
    pub demanded_nm: f64,
    pub delivered_nm: f64,
    pub at_rpm: f64,
}

impl Capped {
    /// One line for `summary.json` `warnings[].detail`.
    pub fn describe(&self) -> String {
        format!(
            "{}: {:.0} Nm demanded, {:.0} Nm delivered (at {:.0} rpm; the largest shortfall, {:.0} Nm), capped for {:.3} s from t = {:.3} s",
            self.limit,
            self.demanded_nm,
            self.delivered_nm,
            self.at_rpm,
            (self.demanded_nm - self.delivered_nm).abs(),
            self.duration_s,
            self.from_s
        )
    }
}

/// Where the envelope capped `demand_nm` (per plant tick) at `engine_speed_rad_s`
/// (same ticks); empty when it never did or the envelope is off.
pub fn capped(
    engine: &EngineParams,
    demand_nm: &[f64],
    engine_speed_rad_s: &[f64],
    tick_s: f64,
) -> Vec<Capped> {
    if engine.envelope == Switch::Off {
        return Vec::new();
    }
    let mut out: Vec<Capped> = Vec::new();
    for (k, (&demand, &speed)) in demand_nm.iter().zip(engine_speed_rad_s).enumerate() {
        let d = delivered_torque(engine, demand, speed);
        let name = match d.limit {
            EngineLimit::FullLoad if demand - d.torque_nm > CAP_TOLERANCE_NM => "full-load",
            EngineLimit::Motoring if d.torque_nm - demand > CAP_TOLERANCE_NM => "motoring",
            _ => continue,
        };
        let t = k as f64 * tick_s;
        let rpm = speed * 30.0 / std::f64::consts::PI;
        match out.iter_mut().find(|c| c.limit == name) {
            Some(c) => {
                c.duration_s += tick_s;
                if (demand - d.torque_nm).abs() > (c.demanded_nm - c.delivered_nm).abs() {
                    c.demanded_nm = demand;
                    c.delivered_nm = d.torque_nm;
                    c.at_rpm = rpm;
                }
            }
            None => out.push(Capped {
                limit: name,
                from_s: t,
                duration_s: tick_s,
                demanded_nm: demand,
                delivered_nm: d.torque_nm,
                at_rpm: rpm,
            }),
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn engine() -> EngineParams {
        plant_rt::params::DrivelineParams::default().engine
    }

    #[test]
    fn a_demand_above_full_load_is_capped_for_as_long_as_it_lasts() {
        let e = engine();
        let w = 2500.0 * std::f64::consts::PI / 30.0; // 138 Nm full load
        let demand: Vec<f64> = (0..1000)
            .map(|k| if k < 400 { 50.0 } else { 260.0 })
            .collect();
        let speed = vec![w; 1000];
        let c = capped(&e, &demand, &speed, 1e-3);
        assert_eq!(c.len(), 1, "{c:?}");
        let c = &c[0];
        assert_eq!(c.limit, "full-load");
        assert!((c.from_s - 0.4).abs() < 1e-9);
        assert!((c.duration_s - 0.6).abs() < 1e-9);
        assert_eq!(c.demanded_nm, 260.0);
        assert!((c.delivered_nm - 138.0).abs() < 1e-9, "{}", c.delivered_nm);
        assert!(c.describe().contains("260 Nm demanded, 138 Nm delivered"));
    }

    #[test]
    fn inside_the_envelope_or_with_it_off_nothing_is_reported() {
        let mut e = engine();
        let w = 2500.0 * std::f64::consts::PI / 30.0;
        let speed = vec![w; 100];
        assert!(capped(&e, &[90.0; 100], &speed, 1e-3).is_empty());
        assert!(capped(&e, &[-40.0; 100], &speed, 1e-3).is_empty());
        e.envelope = Switch::Off;
        assert!(capped(&e, &[260.0; 100], &speed, 1e-3).is_empty());
    }

    #[test]
    fn rig_list_says_a_capped_demand_is_warned_beside_envelope() {
        // `rig list` prints the defaults file, comments included.
        let line = plant_rt::params::DEFAULT_PARAMS_TOML
            .lines()
            .find(|l| l.starts_with("envelope"))
            .unwrap();
        assert!(line.contains("engine-envelope"), "{line}");
    }

    #[test]
    fn an_overrun_below_the_motoring_curve_is_capped_too() {
        let e = engine();
        let w = 2500.0 * std::f64::consts::PI / 30.0; // −42 Nm motoring
        let c = capped(&e, &[-100.0; 10], &[w; 10], 1e-3);
        assert_eq!(c.len(), 1);
        assert_eq!(c[0].limit, "motoring");
        assert!((c[0].delivered_nm + 42.0).abs() < 1e-9);
    }
}
