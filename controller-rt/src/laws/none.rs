//! `none`: the clutch stays clamped at N_0 — the baseline every law is
//! measured against. It never activates, so the ECU stays idle.

use super::{Actuation, Law, LawOutput, Registered, Step};
use crate::calibration::Calibration;

pub const LAW: Registered = Registered {
    name: "none",
    describe: "clutch fully clamped at N_0 (baseline)",
    build: |_, _| Ok(Box::new(NoControl)),
};

#[derive(Debug)]
pub struct NoControl;

impl Law for NoControl {
    fn activates(&self) -> bool {
        false
    }
    /// Never called (the ECU does not activate it); holds N_0 if it were.
    fn act(&mut self, cal: &Calibration, _s: &Step, cmd: &mut Actuation) -> LawOutput {
        cmd.clamp_force_n = cal.nominal_n;
        LawOutput::default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ecu::{Ecu, EcuMode};
    use crate::inputs::EcuInputs;
    use crate::laws::ControllerKind;
    use crate::params::ControllerParams;
    use driveline::DrivelineParams;

    /// A tip-in (800 Nm/s, four times the detection rate) leaves the ECU
    /// idle at N_0 throughout.
    #[test]
    fn a_tip_in_leaves_the_clutch_clamped_at_n0() {
        assert!(!NoControl.activates());
        let plant = DrivelineParams::default();
        let mut e = Ecu::new(ControllerKind::None, &ControllerParams::default(), &plant, 2).unwrap();
        for k in 0..300 {
            let t = k as f64 * 0.01;
            let demand = 10.0 + 80.0 * ((t - 0.5) / 0.1).clamp(0.0, 1.0);
            let out = e.step(&EcuInputs {
                ecu_time_s: t,
                sample_time_s: t,
                engine_speed_rad_s: 250.0,
                wheel_speed_rad_s: 31.25,
                vehicle_speed_mps: 10.0,
                engine_torque_demand_nm: demand,
                engine_torque_nm: demand,
                road_gradient_rad: 0.0,
            });
            assert_eq!(out.mode, EcuMode::Idle, "at {t} s");
            assert_eq!(out.clamp_force_cmd_n, plant.clutch.nominal_clamp_force_n);
            assert_eq!((out.gain, out.engine_torque_limit_nm), (0.0, None));
        }
    }
}
