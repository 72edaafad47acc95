//! The driving scenario the plant plays: gear, initial speed, gradient and
//! the driver's engine-torque demand as a piecewise-linear profile.

use serde::{Deserialize, Serialize};

use crate::params::ParamError;

/// Piecewise-linear engine-torque demand: points (t [s], torque [Nm]),
/// constant before the first and after the last point.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(transparent)]
pub struct TorqueProfile(pub Vec<[f64; 2]>);

impl TorqueProfile {
    pub fn validate(&self, key: &str) -> Result<(), ParamError> {
        if self.0.is_empty() {
            return Err(ParamError::new(
                key,
                "needs at least one [t_s, torque_nm] point",
            ));
        }
        for (i, w) in self.0.iter().enumerate() {
            if !w[0].is_finite() || !w[1].is_finite() {
                return Err(ParamError::new(
                    format!("{key}[{i}]"),
                    "must be finite numbers",
                ));
            }
            if w[1].abs() > 1000.0 {
                return Err(ParamError::new(
                    format!("{key}[{i}]"),
                    format!("torque must be within ±1000 Nm, got {}", w[1]),
                ));
            }
            if i > 0 && w[0] < self.0[i - 1][0] {
                return Err(ParamError::new(
                    format!("{key}[{i}]"),
                    "times must not decrease",
                ));
            }
        }
        Ok(())
    }

    /// Demand at time t [s]. Allocation-free.
    pub fn at(&self, t: f64) -> f64 {
        let pts = &self.0;
        if t < pts[0][0] {
            return pts[0][1];
        }
        for w in pts.windows(2) {
            let ([t0, y0], [t1, y1]) = (w[0], w[1]);
            if t < t1 {
                if t1 == t0 {
                    return y1;
                }
                return y0 + (y1 - y0) * (t - t0) / (t1 - t0);
            }
        }
        pts[pts.len() - 1][1]
    }

    pub fn initial(&self) -> f64 {
        self.0[0][1]
    }
}

/// The part of a scenario the plant needs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DriveScenario {
    /// Gear 1..=5.
    pub gear: u32,
    /// Run length [s].
    pub duration_s: f64,
    /// Initial vehicle speed [m/s]; absent = steady cruise at the initial torque.
    #[serde(default)]
    pub initial_speed_mps: Option<f64>,
    /// Road gradient [rad], positive uphill.
    #[serde(default)]
    pub road_gradient_rad: f64,
    /// Driver's engine-torque demand.
    pub engine_torque: TorqueProfile,
}

impl DriveScenario {
    pub fn validate(&self) -> Result<(), ParamError> {
        if !(1..=5).contains(&self.gear) {
            return Err(ParamError::new(
                "gear",
                format!("must be 1..=5, got {}", self.gear),
            ));
        }
        if !(self.duration_s.is_finite() && self.duration_s > 0.0 && self.duration_s <= 3600.0) {
            return Err(ParamError::new(
                "duration_s",
                format!("must be in (0, 3600] s, got {}", self.duration_s),
            ));
        }
        if let Some(v) = self.initial_speed_mps {
            if !(v.is_finite() && (0.0..=80.0).contains(&v)) {
                return Err(ParamError::new(
                    "initial_speed_mps",
                    format!("must be in [0, 80] m/s, got {v}"),
                ));
            }
        }
        if !(self.road_gradient_rad.is_finite() && self.road_gradient_rad.abs() <= 0.35) {
            return Err(ParamError::new(
                "road_gradient_rad",
                format!("must be within ±0.35 rad, got {}", self.road_gradient_rad),
            ));
        }
        self.engine_torque.validate("engine_torque")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn profile_interpolates_and_holds() {
        let p = TorqueProfile(vec![[6.0, 10.0], [6.1, 90.0]]);
        assert_eq!(p.at(0.0), 10.0);
        assert!((p.at(6.05) - 50.0).abs() < 1e-9);
        assert_eq!(p.at(9.0), 90.0);
        let step = TorqueProfile(vec![[1.0, 0.0], [1.0, 5.0]]);
        assert_eq!(step.at(1.0), 5.0);
        assert!(TorqueProfile(vec![[1.0, 0.0], [0.5, 5.0]])
            .validate("t")
            .is_err());
    }
}
