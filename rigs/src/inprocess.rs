//! Mode `inprocess`: plant (1 kHz), actuator (1 kHz) and controller (100 Hz)
//! stepped in one thread with no IPC. This is the reference schedule; the
//! lockstep processes implement exactly the same one, so a lockstep run over
//! iceoryx2 gives bit-identical signals.
//!
//! Tick k (t_k = k·1 ms), state x_k:
//! 1. the plant samples its sensors S_k;
//! 2. the actuator takes the commands that have arrived (a command issued at
//!    tick j becomes visible at tick j+1+delay) and steps → A_k;
//! 3. the plant takes A_k's clamp force (actuator → plant link) and any
//!    engine-torque limit that has arrived;
//! 4. if k is a multiple of the ECU period (10 ticks by default) the controller steps on the newest sensor
//!    sample that has arrived (sensors → controller link) → C_k;
//! 5. the plant integrates x_k → x_{k+1} over the tick.

use actuator_model::task::ActuatorTask;
use controller_rt::task::ControllerTask;
use hil_bus::link::{ActuatorLink, CommandLink, Link, SensorLink};
use hil_bus::msg::{ActuatorState, ClutchCommand, ControllerState, PlantState, Sensors};
use plant_rt::PlantTask;

use crate::metrics::{self, Analysis, EcuSample, Metrics, Signals};
use crate::spec::RunSpec;


/// Everything one run produced, one entry per sample.
#[derive(Debug, Clone, Default)]
pub struct RunTrace {
    pub sensors: Vec<Sensors>,
    pub plant: Vec<PlantState>,
    pub actuator: Vec<ActuatorState>,
    pub controller: Vec<ControllerState>,
    pub commands: Vec<ClutchCommand>,
}

impl RunTrace {
    /// The metric inputs. `rev_limit_rad_s`: the speed the engine's fuel
    /// cut starts at, for the rev-limiter warning.
    pub fn signals(&self, dt_s: f64, rev_limit_rad_s: Option<f64>) -> Signals {
        Signals {
            dt_s,
            vehicle_accel_mps2: self.plant.iter().map(|p| p.vehicle_accel_mps2).collect(),
            engine_torque_demand_nm: self.sensors.iter().map(|s| s.engine_torque_demand_nm).collect(),
            clutch_work_j: self.plant.iter().map(|p| p.clutch_work_j).collect(),
            clutch_slip_angle_rad: self.plant.iter().map(|p| p.clutch_slip_angle_rad).collect(),
            clutch_slip_speed_rad_s: self.plant.iter().map(|p| p.clutch_slip_speed_rad_s).collect(),
            engine_speed_rad_s: self.plant.iter().map(|p| p.engine_speed_rad_s).collect(),
            clutch_stuck: self.plant.iter().map(|p| p.clutch_stuck != 0).collect(),
            actuator_failsafe: self.actuator.iter().map(|a| a.failsafe != 0).collect(),
            ecu: self
                .controller
                .iter()
                .map(|c| EcuSample {
                    tick: c.header.tick,
                    mode: c.mode,
                    clamp_force_cmd_n: c.clamp_force_cmd_n,
                    repeated_samples: c.repeated_samples,
                    late_samples: c.late_samples,
                })
                .collect(),
            rev_limit_rad_s,
        }
    }

    pub fn metrics(&self, dt_s: f64) -> Metrics {
        metrics::compute(&self.signals(dt_s, None))
    }

    /// Metrics and warnings, with the run's parameters.
    pub fn analyse(&self, spec: &RunSpec) -> Analysis {
        let rev_limit = (spec.params.engine.envelope == plant_rt::params::Switch::On)
            .then(|| plant_rt::engine::fuel_cut_from_rad_s(&spec.params.engine));
        metrics::analyse(&self.signals(spec.params.sim.tick_s, rev_limit))
    }
}

/// Run the scenario in one thread. Deterministic: the same spec gives the
/// same trace, bit for bit.
pub fn run(spec: &RunSpec, session_id: u64) -> anyhow::Result<RunTrace> {
    let mut plant = PlantTask::new(&spec.params, &spec.drive, session_id)?;
    let mut actuator = ActuatorTask::new(&spec.actuator, spec.params.clutch.nominal_clamp_force_n).map_err(anyhow::Error::msg)?;
    let mut controller = ControllerTask::new(spec.kind(), &spec.controller_params, &spec.params, spec.drive.gear)
        .map_err(anyhow::Error::msg)?;
    let tick_s = spec.params.sim.tick_s;
    let mut sensor_link: SensorLink =
        Link::new(&spec.links.sensors_controller, tick_s).map_err(anyhow::Error::msg)?;
    let mut command_link: CommandLink =
        Link::new(&spec.links.controller_actuator, tick_s).map_err(anyhow::Error::msg)?;
    let mut engine_link: CommandLink =
        Link::new(&spec.links.controller_plant, tick_s).map_err(anyhow::Error::msg)?;
    let mut actuator_link: ActuatorLink =
        Link::new(&spec.links.actuator_plant, tick_s).map_err(anyhow::Error::msg)?;

    let ticks = plant.total_ticks() as usize;
    let ecu_every = controller.period_ticks();
    let mut trace = RunTrace {
        sensors: Vec::with_capacity(ticks),
        plant: Vec::with_capacity(ticks),
        actuator: Vec::with_capacity(ticks),
        controller: Vec::with_capacity(ticks / ecu_every as usize + 1),
        commands: Vec::with_capacity(ticks / ecu_every as usize + 1),
    };
    while !plant.done() {
        let k = plant.tick();
        let sensors = plant.sensors(0);
        step_actuator_side(k, &mut actuator, &mut command_link, &mut actuator_link, &mut engine_link, &mut plant, sensors, &mut trace);
        sensor_link.send(k, sensors);
        if k % ecu_every == 0 {
            // Commands are visible to the receivers from the next tick on.
            if let Some(sample) = sensor_link.receive(k).or_else(|| sensor_link.latest()) {
                let (cmd, state) = controller.step(k, &sample.value, 0);
                command_link.send(k + 1, cmd);
                engine_link.send(k + 1, cmd);
                trace.controller.push(state);
                trace.commands.push(cmd);
            } else {
                let cmd = controller.hold(sensors.header);
                command_link.send(k + 1, cmd);
                engine_link.send(k + 1, cmd);
                trace.commands.push(cmd);
            }
        }
        trace.sensors.push(sensors);
        trace.plant.push(plant.state(0));
        plant.advance();
    }
    Ok(trace)
}

#[allow(clippy::too_many_arguments)]
fn step_actuator_side(
    k: u64,
    actuator: &mut ActuatorTask,
    command_link: &mut CommandLink,
    actuator_link: &mut ActuatorLink,
    engine_link: &mut CommandLink,
    plant: &mut PlantTask,
    sensors: Sensors,
    trace: &mut RunTrace,
) {
    if let Some(d) = command_link.receive(k) {
        actuator.on_command(&d.value, k);
    }
    let act = actuator.step(k, sensors.header);
    actuator_link.send(k, act);
    if let Some(d) = actuator_link.receive(k) {
        plant.set_clamp_force(d.value.clamp_force_n);
    }
    if let Some(d) = engine_link.receive(k) {
        let c = d.value;
        plant.set_engine_limit((c.engine_limit_active == 1).then_some(c.engine_torque_limit_nm));
    }
    trace.actuator.push(act);
}
