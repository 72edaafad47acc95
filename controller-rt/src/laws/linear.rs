//! `linear`: the I-type of figs. 17–18 with a constant gain K (§3.7: 600).
//! The clutch-torque limit integrates K·(desired − measured wheel
//! acceleration) over the ECU period from the torque transmitted at
//! activation; eq. 36 turns it into the clamp force. [`IType`] is shared
//! with `gain-scheduled` (eq. 51), which varies K.

use super::{Actuation, Law, LawOutput, Registered, Step};
use crate::calibration::Calibration;
use crate::params::ControllerParams;

pub const LAW: Registered = Registered {
    name: "linear",
    describe: "I-type on the acceleration error, K = 600 (fig. 17-18)",
    build: |_, p| Ok(Box::new(Linear(IType::new(p)))),
};

/// The I-type integrator on the clutch-torque limit.
#[derive(Debug)]
pub struct IType {
    /// K at activation [Nm per rad/s² per s] (`controller.gain`).
    pub k0: f64,
    /// Bound the limit by the predicted clutch torque (`predictive_cap`).
    predictive_cap: bool,
    /// ... grown by K(t)/K(0) (`schedule_scales_cap`).
    scales_cap: bool,
}

impl IType {
    pub fn new(p: &ControllerParams) -> Self {
        IType {
            k0: p.gain,
            predictive_cap: p.predictive_cap,
            scales_cap: p.schedule_scales_cap,
        }
    }

    /// One integration step at gain `gain`. Bounded on the side of the
    /// predicted torque's sign (traction or overrun) by the predictive
    /// maximum of §3.1–3.2 (the anti-windup too), or by the nominal
    /// capacity without it.
    pub fn integrate(&self, gain: f64, cal: &Calibration, s: &Step, cmd: &mut Actuation) {
        let predicted_torque = s.predicted_torque_nm;
        let authority = if self.scales_cap { gain / self.k0 } else { 1.0 };
        let bound = if self.predictive_cap {
            (authority * predicted_torque.abs()).min(cal.max_torque())
        } else {
            cal.max_torque()
        };
        let (lo, hi) = if predicted_torque >= 0.0 {
            (0.0, bound)
        } else {
            (-bound, 0.0)
        };
        cmd.clutch_torque_limit_nm =
            (cmd.clutch_torque_limit_nm + gain * s.error_rad_s2 * cal.period_s).clamp(lo, hi);
        cmd.clamp_force_n = cal.clamp_for_torque(cmd.clutch_torque_limit_nm);
    }
}

#[derive(Debug)]
pub struct Linear(pub IType);

impl Law for Linear {
    fn act(&mut self, cal: &Calibration, s: &Step, cmd: &mut Actuation) -> LawOutput {
        let gain = self.0.k0;
        self.0.integrate(gain, cal, s, cmd);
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
    fn the_limit_integrates_k_times_the_error_over_the_period() {
        let p = ControllerParams::default();
        let (cal, shaper) = calibration(&p);
        let mut law = Linear(IType::new(&p));
        let mut cmd = Actuation {
            clamp_force_n: 4000.0,
            clutch_torque_limit_nm: 40.0,
        };
        // 600 · 0.5 rad/s² · 0.01 s = 3 Nm per step.
        for k in 1..=5 {
            let out = law.act(&cal, &step(&shaper, 0.01 * k as f64, 0.5, 60.0), &mut cmd);
            assert_eq!(out.gain, 600.0);
            assert!((cmd.clutch_torque_limit_nm - (40.0 + 3.0 * k as f64)).abs() < 1e-9);
            assert_eq!(cmd.clamp_force_n, cmd.clutch_torque_limit_nm / cal.torque_per_n);
        }
        // A negative error integrates down, not below 0 in traction.
        cmd.clutch_torque_limit_nm = 1.0;
        law.act(&cal, &step(&shaper, 0.1, -0.5, 60.0), &mut cmd);
        assert_eq!(cmd.clutch_torque_limit_nm, 0.0);
        assert_eq!(cmd.clamp_force_n, cal.floor_n);
    }

    #[test]
    fn bounded_by_the_nominal_capacity_or_the_predicted_torque() {
        let p = ControllerParams::default();
        let (cal, shaper) = calibration(&p);
        let mut law = Linear(IType::new(&p));
        let mut cmd = Actuation {
            clamp_force_n: 4000.0,
            clutch_torque_limit_nm: cal.max_torque() - 1.0,
        };
        law.act(&cal, &step(&shaper, 0.1, 10.0, 60.0), &mut cmd);
        assert_eq!(cmd.clutch_torque_limit_nm, cal.max_torque());
        assert_eq!(cmd.clamp_force_n, cal.nominal_n);
        // Overrun: the limit lies in [−max, 0].
        cmd.clutch_torque_limit_nm = 5.0;
        law.act(&cal, &step(&shaper, 0.1, 0.0, -60.0), &mut cmd);
        assert_eq!(cmd.clutch_torque_limit_nm, 0.0);

        let capped = ControllerParams {
            predictive_cap: true,
            ..Default::default()
        };
        let mut law = Linear(IType::new(&capped));
        cmd.clutch_torque_limit_nm = 59.0;
        law.act(&cal, &step(&shaper, 0.1, 10.0, 60.0), &mut cmd);
        assert_eq!(cmd.clutch_torque_limit_nm, 60.0);
        cmd.clutch_torque_limit_nm = -59.0;
        law.act(&cal, &step(&shaper, 0.1, -10.0, -60.0), &mut cmd);
        assert_eq!(cmd.clutch_torque_limit_nm, -60.0);
    }
}
