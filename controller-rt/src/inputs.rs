//! What the ECU sees of the plant: one step's signals, from the bus's
//! `Sensors` sample (and nothing else).

/// The only signals the ECU sees. Built from the bus's `Sensors` message.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct EcuInputs {
    /// The ECU's own time at this step (its cycle × period) [s]: timers,
    /// the gain schedule and the hand-back run on it.
    pub ecu_time_s: f64,
    /// Plant time at which the sensor sample was taken (its stamp) [s]:
    /// derivatives and rates run on it.
    pub sample_time_s: f64,
    pub engine_speed_rad_s: f64,
    pub wheel_speed_rad_s: f64,
    /// Vehicle speed from the undriven wheels [m/s].
    pub vehicle_speed_mps: f64,
    /// Driver's torque demand (pedal map) [Nm].
    pub engine_torque_demand_nm: f64,
    /// Delivered engine torque (engine ECU: the engine map at this speed) [Nm].
    pub engine_torque_nm: f64,
    pub road_gradient_rad: f64,
}

impl EcuInputs {
    /// The inputs of an ECU step at `ecu_time_s` on the sensor sample `s`.
    pub fn from_sensors(s: &hil_core::msg::Sensors, ecu_time_s: f64) -> Self {
        EcuInputs {
            ecu_time_s,
            sample_time_s: s.header.sim_time_ns as f64 * 1e-9,
            engine_speed_rad_s: s.engine_speed_rad_s,
            wheel_speed_rad_s: s.wheel_speed_rad_s,
            vehicle_speed_mps: s.vehicle_speed_mps,
            engine_torque_demand_nm: s.engine_torque_demand_nm,
            engine_torque_nm: s.engine_torque_nm,
            road_gradient_rad: s.road_gradient_rad,
        }
    }
}
