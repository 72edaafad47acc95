//! `rule-based`, eq. 42: the clamp force steps ±`rule_step_n` per ECU step
//! (down when the wheels accelerate more than desired, up when less),
//! inside a band at the eq. 36 force for the desired acceleration.

use super::{Actuation, Law, LawOutput, Registered, Step};
use crate::calibration::Calibration;
use crate::params::{ControllerParams, RuleBand};

pub const LAW: Registered = Registered {
    name: "rule-based",
    describe: "eq. 42: N -/+ 10 N per 10 ms inside a band around the eq. 36 force",
    build: |_, p| Ok(Box::new(RuleBased::new(p))),
};

#[derive(Debug)]
pub struct RuleBased {
    step_n: f64,
    band_n: f64,
    band: RuleBand,
}

impl RuleBased {
    pub fn new(p: &ControllerParams) -> Self {
        RuleBased {
            step_n: p.rule_step_n,
            band_n: p.rule_band_n,
            band: p.rule_band,
        }
    }

    /// The band [N] at the eq. 36 force for `predicted_torque` (see [`RuleBand`]).
    fn band(&self, cal: &Calibration, predicted_torque: f64) -> (f64, f64) {
        let n36 = cal.clamp_for_torque(predicted_torque);
        match self.band {
            RuleBand::Below => (n36 - self.band_n, n36),
            RuleBand::Centred => (n36 - self.band_n, n36 + self.band_n),
        }
    }
}

impl Law for RuleBased {
    /// Start at the top of the band.
    fn activate(&mut self, cal: &Calibration, s: &Step, cmd: &mut Actuation) {
        cmd.clamp_force_n = self.band(cal, s.predicted_torque_nm).1;
    }

    /// Eq. 42: ±step inside the band, re-clamped to the actuator's force limits.
    fn act(&mut self, cal: &Calibration, s: &Step, cmd: &mut Actuation) -> LawOutput {
        let (lo, hi) = self.band(cal, s.predicted_torque_nm);
        let step = if s.error_rad_s2 < 0.0 {
            -self.step_n
        } else {
            self.step_n
        };
        let (force_lo, force_hi) = cal.force_limits();
        cmd.clamp_force_n = (cmd.clamp_force_n + step)
            .clamp(lo, hi)
            .clamp(force_lo, force_hi);
        cmd.clutch_torque_limit_nm = cmd.clamp_force_n * cal.torque_per_n;
        LawOutput::default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::laws::testing::{calibration, step};

    #[test]
    fn it_starts_at_the_top_of_the_band_and_steps_10_n_each_way() {
        let p = ControllerParams::default();
        let (cal, shaper) = calibration(&p);
        let mut law = RuleBased::new(&p);
        // 60 Nm predicted: N_36 = 60 / (μ r_c faces) (margin 1).
        let n36 = 60.0 / cal.torque_per_n;
        assert!(n36 > 1000.0 && n36 < cal.nominal_n, "{n36}");
        let mut cmd = Actuation::default();
        law.activate(&cal, &step(&shaper, 0.0, 1.0, 60.0), &mut cmd);
        assert_eq!(cmd.clamp_force_n, n36);
        // Too little acceleration: +10 N, but not above the band's top.
        law.act(&cal, &step(&shaper, 0.01, 1.0, 60.0), &mut cmd);
        assert_eq!(cmd.clamp_force_n, n36);
        // Too much: −10 N per step, down to the bottom N_36 − 300 N.
        for k in 1..=40 {
            let out = law.act(&cal, &step(&shaper, 0.01 * k as f64, -1.0, 60.0), &mut cmd);
            let want = (n36 - 10.0 * k as f64).max(n36 - 300.0);
            assert!((cmd.clamp_force_n - want).abs() < 1e-9, "step {k}");
            assert_eq!(cmd.clutch_torque_limit_nm, cmd.clamp_force_n * cal.torque_per_n);
            assert_eq!(out, LawOutput::default());
        }
        // And back up by 10 N.
        law.act(&cal, &step(&shaper, 0.5, 0.5, 60.0), &mut cmd);
        assert!((cmd.clamp_force_n - (n36 - 290.0)).abs() < 1e-9);
    }

    #[test]
    fn the_centred_band_reaches_above_the_eq36_force() {
        let p = ControllerParams {
            rule_band: RuleBand::Centred,
            ..Default::default()
        };
        let (cal, shaper) = calibration(&p);
        let mut law = RuleBased::new(&p);
        // Overrun: eq. 36 holds the magnitude.
        let n36 = 60.0 / cal.torque_per_n;
        let mut cmd = Actuation::default();
        law.activate(&cal, &step(&shaper, 0.0, 1.0, -60.0), &mut cmd);
        assert_eq!(cmd.clamp_force_n, n36 + 300.0);
        law.act(&cal, &step(&shaper, 0.01, 1.0, -60.0), &mut cmd);
        assert_eq!(cmd.clamp_force_n, n36 + 300.0);
    }

    #[test]
    fn the_band_is_clamped_to_the_force_limits() {
        let p = ControllerParams::default();
        let (cal, shaper) = calibration(&p);
        let mut law = RuleBased::new(&p);
        // 0 Nm predicted: the band [floor − 300, floor]; never below the floor.
        let mut cmd = Actuation {
            clamp_force_n: 600.0,
            ..Default::default()
        };
        for k in 0..20 {
            law.act(&cal, &step(&shaper, 0.01 * k as f64, -1.0, 0.0), &mut cmd);
            assert_eq!(cmd.clamp_force_n, cal.floor_n);
        }
        assert_eq!(cal.floor_n, 500.0);
    }
}
