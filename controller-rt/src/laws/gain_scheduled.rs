//! `gain-scheduled`, eq. 51: the I-type of `linear` with K = K_0 for
//! `schedule_hold_s` after activation, then K_0 + slope·(t − t_0 − hold)
//! (paper: 600, then 600 + 600(t − 0.3)).

use super::linear::IType;
use super::{Actuation, Law, LawOutput, Registered, Step};
use crate::calibration::Calibration;
use crate::params::ControllerParams;

pub const LAW: Registered = Registered {
    name: "gain-scheduled",
    describe: "eq. 51: K = 600, then 600 + 600 (t - 0.3) (default)",
    build: |_, p| Ok(Box::new(GainScheduled::new(p))),
};

#[derive(Debug)]
pub struct GainScheduled {
    itype: IType,
    hold_s: f64,
    slope_per_s: f64,
}

impl GainScheduled {
    pub fn new(p: &ControllerParams) -> Self {
        GainScheduled {
            itype: IType::new(p),
            hold_s: p.schedule_hold_s,
            slope_per_s: p.schedule_slope_per_s,
        }
    }

    /// Eq. 51: K at `active_for_s` after activation.
    pub fn gain(&self, active_for_s: f64) -> f64 {
        let mut gain = self.itype.k0;
        if active_for_s > self.hold_s {
            gain += self.slope_per_s * (active_for_s - self.hold_s);
        }
        gain
    }
}

impl Law for GainScheduled {
    fn act(&mut self, cal: &Calibration, s: &Step, cmd: &mut Actuation) -> LawOutput {
        let gain = self.gain(s.active_for_s);
        self.itype.integrate(gain, cal, s, cmd);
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
    fn eq51_holds_k0_then_ramps_600_per_second() {
        let law = GainScheduled::new(&ControllerParams::default());
        assert_eq!(law.gain(0.0), 600.0);
        assert_eq!(law.gain(0.3), 600.0);
        assert!((law.gain(0.8) - 900.0).abs() < 1e-9);
        assert!((law.gain(1.3) - 1200.0).abs() < 1e-9);
    }

    #[test]
    fn it_integrates_at_the_scheduled_gain() {
        let p = ControllerParams::default();
        let (cal, shaper) = calibration(&p);
        let mut law = GainScheduled::new(&p);
        let mut cmd = Actuation {
            clamp_force_n: 4000.0,
            clutch_torque_limit_nm: 40.0,
        };
        // K = 900 at 0.8 s: 900 · 0.5 · 0.01 = 4.5 Nm.
        let out = law.act(&cal, &step(&shaper, 0.8, 0.5, 60.0), &mut cmd);
        assert!((out.gain - 900.0).abs() < 1e-9);
        assert!((cmd.clutch_torque_limit_nm - 44.5).abs() < 1e-9);
    }

    #[test]
    fn the_scaled_cap_grows_with_k_over_k0() {
        let p = ControllerParams {
            predictive_cap: true,
            schedule_scales_cap: true,
            ..Default::default()
        };
        let (cal, shaper) = calibration(&p);
        let mut law = GainScheduled::new(&p);
        let mut cmd = Actuation {
            clamp_force_n: 4000.0,
            clutch_torque_limit_nm: 60.0,
        };
        // K(0.8)/K(0) = 1.5: the bound is 1.5 · 40 Nm = 60 Nm, held.
        law.act(&cal, &step(&shaper, 0.8, 10.0, 40.0), &mut cmd);
        assert!((cmd.clutch_torque_limit_nm - 60.0).abs() < 1e-9);
        // Without the scaling it is 40 Nm.
        let mut plain = GainScheduled::new(&ControllerParams {
            predictive_cap: true,
            ..Default::default()
        });
        plain.act(&cal, &step(&shaper, 0.8, 10.0, 40.0), &mut cmd);
        assert_eq!(cmd.clutch_torque_limit_nm, 40.0);
    }
}
