//! What the plant task steps: a model of the driveline behind one trait, so
//! the rig's own [`Driveline`] and an imported FMU (`plant-rt/fmu`) take the
//! same place. The task keeps what belongs to the rig, not to the model: the
//! scenario's demand, the ECU's engine-torque limit, the speed sensors'
//! averaging window and the bus messages.
//!
//! The contract is co-simulation's (FMI 2.0 CS): inputs are held over a tick;
//! [`PlantModel::outputs`] are the signals at the current instant with the
//! given inputs applied (direct feedthrough allowed); [`PlantModel::step`]
//! integrates one tick.

use crate::engine;
use crate::model::{Driveline, PlantInputs};
use crate::params::EngineParams;

/// The inputs over one tick, as the rig knows them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ModelInputs {
    /// The engine torque requested [Nm]: the driver's demand, or the ECU's
    /// engine-torque limit where it is lower. The model applies the engine's
    /// envelope.
    pub engine_torque_request_nm: f64,
    /// Clutch clamp force [N] (from the actuator).
    pub clamp_force_n: f64,
    /// Road gradient [rad], positive uphill.
    pub road_gradient_rad: f64,
    /// Gear (1-based).
    pub gear: u32,
}

/// The driveline's signals at one instant: every physical field of
/// `PlantState`. A model that does not provide a signal gives NaN (the rig
/// reports it missing, never as a value).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ModelOutputs {
    /// Engine torque delivered (within the envelope) [Nm].
    pub engine_torque_nm: f64,
    pub engine_speed_rad_s: f64,
    pub clutch_disc_speed_rad_s: f64,
    pub clutch_slip_speed_rad_s: f64,
    pub clutch_friction_torque_nm: f64,
    /// Slip friction capacity [Nm] (0 for a rigid clutch, as logged).
    pub clutch_capacity_nm: f64,
    pub clamp_force_n: f64,
    pub damper_twist_rad: f64,
    pub damper_torque_nm: f64,
    pub transmission_speed_rad_s: f64,
    pub shaft_twist_rad: f64,
    pub shaft_torque_nm: f64,
    pub wheel_speed_rad_s: f64,
    pub tire_slip: f64,
    pub tire_force_n: f64,
    pub vehicle_speed_mps: f64,
    pub vehicle_accel_mps2: f64,
    pub vehicle_position_m: f64,
    pub clutch_work_j: f64,
    pub clutch_slip_angle_rad: f64,
    /// 0/1 flags (NaN when the model does not provide them).
    pub clutch_stuck: f64,
    pub backlash_contact: f64,
}

/// The three speeds the speed sensors average [rad/s, rad/s, m/s].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Speeds {
    pub engine_rad_s: f64,
    pub wheel_rad_s: f64,
    pub vehicle_mps: f64,
}

/// Why a model could not step (an FMU's `fmi2DoStep` returning an error or
/// discarding): the run ends there, with the trace up to it.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{0}")]
pub struct ModelFault(pub String);

/// A driveline model the plant task can step. Real-time safe in every
/// implementation: `outputs`, `speeds` and `step` do not allocate, lock or
/// do I/O on their success path.
pub trait PlantModel {
    /// Signals at the current instant with inputs `u` applied.
    fn outputs(&mut self, u: &ModelInputs) -> ModelOutputs;
    /// The speeds at the current instant (states: independent of the inputs).
    fn speeds(&mut self) -> Speeds;
    /// Integrate one tick of `h_s` seconds from `t_s` with `u` held.
    fn step(&mut self, u: &ModelInputs, t_s: f64, h_s: f64) -> Result<(), ModelFault>;
    /// The gear the model runs in.
    fn gear(&self) -> u32;
}

/// The rig's own driveline (paper §2) with the engine's torque envelope in
/// front of it: the default plant.
#[derive(Debug, Clone)]
pub struct NativeDriveline {
    pub driveline: Driveline,
    pub engine: EngineParams,
}

impl NativeDriveline {
    /// The driveline's inputs for `u`: the envelope applied at the engine
    /// speed at the start of the tick (a sampled engine ECU).
    pub fn plant_inputs(&self, u: &ModelInputs) -> PlantInputs {
        let speed = self.driveline.state().engine_speed_rad_s();
        PlantInputs {
            engine_torque_nm: engine::delivered_torque(
                &self.engine,
                u.engine_torque_request_nm,
                speed,
            )
            .torque_nm,
            clamp_force_n: u.clamp_force_n,
            road_gradient_rad: u.road_gradient_rad,
        }
    }
}

impl PlantModel for NativeDriveline {
    fn outputs(&mut self, u: &ModelInputs) -> ModelOutputs {
        let p = self.plant_inputs(u);
        let s = self.driveline.state();
        let o = self.driveline.outputs(&p);
        ModelOutputs {
            engine_torque_nm: p.engine_torque_nm,
            engine_speed_rad_s: s.engine_speed_rad_s(),
            clutch_disc_speed_rad_s: s.clutch_disc_speed_rad_s(),
            clutch_slip_speed_rad_s: s.clutch_slip_speed_rad_s(),
            clutch_friction_torque_nm: o.clutch_friction_torque_nm,
            clutch_capacity_nm: if o.clutch_capacity_nm.is_finite() {
                o.clutch_capacity_nm
            } else {
                0.0
            },
            clamp_force_n: o.clamp_force_n,
            damper_twist_rad: s.damper_twist_rad(),
            damper_torque_nm: o.damper_torque_nm,
            transmission_speed_rad_s: s.transmission_speed_rad_s(),
            shaft_twist_rad: s.shaft_twist_rad(),
            shaft_torque_nm: o.shaft_torque_nm,
            wheel_speed_rad_s: s.wheel_speed_rad_s(),
            tire_slip: s.tire_slip(),
            tire_force_n: o.tire_force_n,
            vehicle_speed_mps: s.vehicle_speed_mps(),
            vehicle_accel_mps2: o.vehicle_accel_mps2,
            vehicle_position_m: s.vehicle_position_m(),
            clutch_work_j: s.clutch_work_j(),
            clutch_slip_angle_rad: s.clutch_slip_angle_rad(),
            clutch_stuck: f64::from(u8::from(o.clutch_stuck)),
            backlash_contact: f64::from(u8::from(o.backlash_contact)),
        }
    }

    fn speeds(&mut self) -> Speeds {
        let s = self.driveline.state();
        Speeds {
            engine_rad_s: s.engine_speed_rad_s(),
            wheel_rad_s: s.wheel_speed_rad_s(),
            vehicle_mps: s.vehicle_speed_mps(),
        }
    }

    fn step(&mut self, u: &ModelInputs, _t_s: f64, _h_s: f64) -> Result<(), ModelFault> {
        let p = self.plant_inputs(u);
        self.driveline.step(&p);
        Ok(())
    }

    fn gear(&self) -> u32 {
        self.driveline.gear()
    }
}
