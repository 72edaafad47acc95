//! What the ECU derives from the parameters once, at start, and every law
//! shares: the vehicle as the ECU knows it and eq. 28, 36, 44.

use crate::inputs::EcuInputs;
use crate::params::{ControllerParams, EcuPhases, Eq36Friction};
use driveline::engine;
use driveline::params::{DrivelineParams, Switch};
use driveline::SimplifiedModel;
use hil_core::error::FieldError;

/// What the ECU derives from the parameters once, at start: the vehicle as
/// the ECU knows it, and the equations every law shares (eq. 28, 36, 44).
#[derive(Debug, Clone)]
pub struct Calibration {
    /// ECU period [s].
    pub period_s: f64,
    /// Overall ratio n.
    pub ratio: f64,
    pub wheel_radius_m: f64,
    /// I_c = 2 I_w + m r² [kg·m²].
    pub lumped_inertia: f64,
    pub engine_inertia: f64,
    /// Eq. 39 / 40 [rad/s² per Nm].
    pub gain_engine: f64,
    pub gain_load: f64,
    /// Eq. 36: clutch torque per newton of clamp force, μ·r_c·faces / margin [m].
    pub torque_per_n: f64,
    /// Nominal clamp force N_0 [N].
    pub nominal_n: f64,
    /// The lowest clamp force any command takes [N] (`controller.ecu`: the
    /// rig's floor, or 0 for the paper's ECU).
    pub floor_n: f64,
    /// Damped shuffle frequency of the simplified model [rad/s] ...
    pub shuffle_wd_rad_s: f64,
    /// ... and its damping ratio.
    pub shuffle_zeta: f64,
    // Road-load model for T_t (eq. 28).
    mass: f64,
    gravity: f64,
    rolling: f64,
    drag: f64,
    resistance: bool,
    /// The engine map (full-load curve), as an engine ECU knows it.
    engine: driveline::params::EngineParams,
}

impl Calibration {
    /// From the driveline parameters (gear fixed for the run) and the
    /// `[controller]` options (validated first).
    pub fn new(
        p: &ControllerParams,
        plant: &DrivelineParams,
        gear: u32,
    ) -> Result<Self, FieldError> {
        p.validate()?;
        p.period_ticks(plant.sim.tick_s)?;
        let model =
            SimplifiedModel::new(plant, gear).map_err(|e| FieldError::new(e.key, e.reason))?;
        let (wn, zeta) = model.shuffle_mode();
        let wd = wn * (1.0 - zeta * zeta).max(1e-6).sqrt();
        let mu = match p.eq36_mu {
            Eq36Friction::Stick => plant.clutch.mu_stick,
            Eq36Friction::Slip => plant.clutch.mu_slip,
        };
        let nominal_n = plant.clutch.nominal_clamp_force_n;
        Ok(Calibration {
            period_s: p.period_s(),
            ratio: model.ratio,
            wheel_radius_m: plant.wheel.radius_m,
            lumped_inertia: model.lumped_inertia_kg_m2,
            engine_inertia: plant.engine.flywheel_inertia_kg_m2,
            gain_engine: model.dc_gain_engine(),
            gain_load: model.dc_gain_load(),
            torque_per_n: mu * plant.clutch_torque_per_mu_n() / p.eq36_margin,
            nominal_n,
            floor_n: match p.ecu {
                EcuPhases::Rig => p.min_clamp_force_n.min(nominal_n),
                // The paper has no floor: the actuator's own range.
                EcuPhases::Paper => 0.0,
            },
            shuffle_wd_rad_s: wd,
            shuffle_zeta: zeta,
            mass: plant.vehicle.mass_kg,
            gravity: plant.vehicle.gravity_mps2,
            rolling: plant.vehicle.rolling_resistance,
            drag: 0.5
                * plant.vehicle.air_density_kg_m3
                * plant.vehicle.drag_coefficient
                * plant.vehicle.frontal_area_m2,
            resistance: plant.model.resistance == Switch::On,
            engine: plant.engine.clone(),
        })
    }

    /// Load torque at the wheels T_t (eq. 28) from the wheel speed and gradient.
    pub fn load_torque(&self, inp: &EcuInputs) -> f64 {
        if !self.resistance {
            return 0.0;
        }
        let v = inp.vehicle_speed_mps;
        let f = self.rolling
            * self.mass
            * self.gravity
            * inp.road_gradient_rad.cos()
            * if v > 0.05 { 1.0 } else { v / 0.05 }
            + self.drag * v * v.abs()
            + self.mass * self.gravity * inp.road_gradient_rad.sin();
        f * self.wheel_radius_m
    }

    /// Clutch torque the driveline needs to follow wheel acceleration
    /// `wheel_accel` (eq. 44) [Nm], signed (negative in overrun).
    pub fn clutch_torque_for(&self, wheel_accel: f64, load: f64) -> f64 {
        (self.lumped_inertia * wheel_accel + load) / self.ratio
    }

    /// Slip torque at the nominal clamp force [Nm].
    pub fn max_torque(&self) -> f64 {
        self.nominal_n * self.torque_per_n
    }

    /// The clamp-force limits every command stays within [N].
    pub fn force_limits(&self) -> (f64, f64) {
        (self.floor_n, self.nominal_n)
    }

    /// Eq. 36: clamp force for a clutch-torque limit. The clutch holds |T|
    /// whichever way the torque flows (traction or overrun).
    pub fn clamp_for_torque(&self, torque_nm: f64) -> f64 {
        let (lo, hi) = self.force_limits();
        (torque_nm.abs() / self.torque_per_n).clamp(lo, hi)
    }

    /// T_f of eq. 41: the torque the engine delivers for the driver's demand
    /// at the measured engine speed — "calculated from the engine map by the
    /// data from the engine speed sensor and electronic gas pedal sensor"
    /// (§3.2). Independent of any limit the ECU itself puts on the engine.
    pub fn engine_torque_for_eq41(&self, demand_nm: f64, engine_speed_rad_s: f64) -> f64 {
        engine::delivered_torque(&self.engine, demand_nm, engine_speed_rad_s).torque_nm
    }
}
