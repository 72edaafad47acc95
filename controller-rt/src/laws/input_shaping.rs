//! `input-shaping` (beyond the paper): the clutch passes the torque that
//! gives the acceleration of the ZV-shaped demand — two steps half a
//! shuffle period apart cancel the mode — plus a small I-trim on the
//! acceleration error.

use super::{Actuation, Law, LawOutput, Registered, Step};
use crate::calibration::Calibration;
use crate::params::ControllerParams;

pub const LAW: Registered = Registered {
    name: "input-shaping",
    describe: "model-based: ZV-shaped clutch torque limit at the shuffle mode + I trim",
    build: |_, p| Ok(Box::new(InputShaping::new(p))),
};

/// The trim's bound, as a fraction of the nominal slip torque.
const TRIM_FRACTION: f64 = 0.2;

#[derive(Debug)]
pub struct InputShaping {
    /// I-trim gain [Nm per rad/s² per s] (`shaping_trim_gain`).
    trim_gain: f64,
    /// The integrated trim on top of the feed-forward [Nm].
    trim_nm: f64,
}

impl InputShaping {
    pub fn new(p: &ControllerParams) -> Self {
        InputShaping {
            trim_gain: p.shaping_trim_gain,
            trim_nm: 0.0,
        }
    }
}

impl Law for InputShaping {
    fn activate(&mut self, _cal: &Calibration, _s: &Step, _cmd: &mut Actuation) {
        self.trim_nm = 0.0;
    }

    fn act(&mut self, cal: &Calibration, s: &Step, cmd: &mut Actuation) -> LawOutput {
        let gain = self.trim_gain;
        // The shaper mixes this step's T_f with the demand it holds.
        let shaped = s.shaper.shaped(s.engine_torque_nm);
        let shaped_accel = cal.gain_engine * shaped + cal.gain_load * s.load_torque_nm;
        let feed_forward = cal.clutch_torque_for(shaped_accel, s.load_torque_nm);
        let trim_max = TRIM_FRACTION * cal.max_torque();
        self.trim_nm =
            (self.trim_nm + gain * s.error_rad_s2 * cal.period_s).clamp(-trim_max, trim_max);
        cmd.clutch_torque_limit_nm =
            (feed_forward + self.trim_nm).clamp(-cal.max_torque(), cal.max_torque());
        cmd.clamp_force_n = cal.clamp_for_torque(cmd.clutch_torque_limit_nm);
        LawOutput {
            gain,
            engine_torque_limit_nm: None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::laws::testing::{calibration, step};

    #[test]
    fn feed_forward_of_the_shaped_demand_plus_the_trim() {
        let p = ControllerParams::default();
        let (cal, mut shaper) = calibration(&p);
        // Steady demand 10 Nm in the history, 90 Nm now.
        shaper.push(10.0);
        shaper.push(90.0);
        let mut law = InputShaping::new(&p);
        let mut cmd = Actuation::default();
        law.activate(&cal, &step(&shaper, 0.0, 0.0, 60.0), &mut cmd);
        // T_f = 90 Nm now, the shaper still holds 10 Nm: A1·90 + (1 − A1)·10.
        let a1 = shaper.a1();
        let shaped = a1 * 90.0 + (1.0 - a1) * 10.0;
        // Eq. 44 at the shaped demand's eq. 41 acceleration (no road load here).
        let ff = cal.lumped_inertia * (cal.gain_engine * shaped) / cal.ratio;
        // Trim: 200 · 0.5 rad/s² · 0.01 s = 1 Nm per step.
        for k in 1..=3 {
            let out = law.act(&cal, &step(&shaper, 0.01 * k as f64, 0.5, 60.0), &mut cmd);
            assert_eq!(out.gain, 200.0);
            let want = ff + k as f64;
            assert!(
                (cmd.clutch_torque_limit_nm - want).abs() < 1e-9,
                "step {k}: {} vs {want}",
                cmd.clutch_torque_limit_nm
            );
            assert!((cmd.clamp_force_n - cal.clamp_for_torque(want)).abs() < 1e-6);
        }
        // The trim saturates at 20 % of the nominal slip torque ...
        for _ in 0..10_000 {
            law.act(&cal, &step(&shaper, 1.0, 10.0, 60.0), &mut cmd);
        }
        assert!((law.trim_nm - 0.2 * cal.max_torque()).abs() < 1e-9);
        // ... and a new activation restarts it.
        law.activate(&cal, &step(&shaper, 0.0, 0.0, 60.0), &mut cmd);
        assert_eq!(law.trim_nm, 0.0);
    }
}
