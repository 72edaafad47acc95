//! `engine-shaping`: the engine-side baseline the paper argues against —
//! the clutch stays clamped at N_0 and the engine torque is limited to the
//! ZV-shaped demand instead.

use super::{Actuation, Law, LawOutput, Registered, Step};
use crate::calibration::Calibration;

pub const LAW: Registered = Registered {
    name: "engine-shaping",
    describe: "engine-side baseline: ZV-shaped engine torque, clutch clamped",
    build: |_, _| Ok(Box::new(EngineShaping)),
};

#[derive(Debug)]
pub struct EngineShaping;

impl Law for EngineShaping {
    fn act(&mut self, cal: &Calibration, s: &Step, cmd: &mut Actuation) -> LawOutput {
        cmd.clamp_force_n = cal.nominal_n;
        LawOutput {
            gain: 0.0,
            engine_torque_limit_nm: Some(s.shaper.shaped(s.inputs.engine_torque_demand_nm)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::laws::testing::{calibration, step};
    use crate::params::ControllerParams;

    #[test]
    fn the_clutch_stays_clamped_and_the_engine_gets_the_shaped_demand() {
        let (cal, mut shaper) = calibration(&ControllerParams::default());
        shaper.push(10.0);
        shaper.push(90.0);
        let mut cmd = Actuation {
            clamp_force_n: 1234.0,
            clutch_torque_limit_nm: 7.0,
        };
        // The step's demand is 90 Nm; the shaper holds 10 Nm.
        let out = EngineShaping.act(&cal, &step(&shaper, 0.1, 1.0, 60.0), &mut cmd);
        let a1 = shaper.a1();
        assert_eq!(
            out.engine_torque_limit_nm,
            Some(a1 * 90.0 + (1.0 - a1) * 10.0)
        );
        assert_eq!(cmd.clamp_force_n, cal.nominal_n);
        assert_eq!(cmd.clutch_torque_limit_nm, 7.0, "left as it was");
    }
}
