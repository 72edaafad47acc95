//! The plant as a task (copper-rs style): its model (the rig's driveline, or
//! an FMU: [`PlantModel`]) plus the scenario it plays, the speed sensors and
//! the consumption map, speaking the bus's message types. Used unchanged by
//! the plant-rt process and by the rig's in-process loop, so both step
//! identically. No I/O and no clocks here: timestamps are passed in.

use hil_core::msg::{Consumed, Header, PlantState, Sensors};
use hil_core::schedule::{PlantIn, PlantOut, Task};
use hil_core::topology::TaskId;

use crate::engine::{self, EngineLimit};
use crate::equilibrium::{driveline_at, OperatingPoint};
use crate::model::Driveline;
use crate::params::{DrivelineParams, ParamError};
use crate::plant_model::{
    ModelFault, ModelInputs, ModelOutputs, NativeDriveline, PlantModel, Speeds,
};
use crate::scenario::DriveScenario;

/// Speed sensors report the mean speed over this many ticks (10 ms), as a
/// tooth-counting wheel-speed sensor does over the ECU's sample interval.
/// This is also the anti-aliasing the 100 Hz ECU needs: the driveline has
/// lightly damped modes near and above its 50 Hz Nyquist frequency.
pub const SPEED_SENSOR_WINDOW: usize = 10;

/// The speed sensors: each reports the mean of its speed over the last
/// [`SPEED_SENSOR_WINDOW`] ticks (a ring indexed by tick).
#[derive(Debug, Clone, Copy)]
pub struct SpeedSensors {
    engine: [f64; SPEED_SENSOR_WINDOW],
    wheel: [f64; SPEED_SENSOR_WINDOW],
    vehicle: [f64; SPEED_SENSOR_WINDOW],
}

impl SpeedSensors {
    /// Sensors that have seen `v` for a whole window (a steady start).
    pub fn new(v: Speeds) -> Self {
        SpeedSensors {
            engine: [v.engine_rad_s; SPEED_SENSOR_WINDOW],
            wheel: [v.wheel_rad_s; SPEED_SENSOR_WINDOW],
            vehicle: [v.vehicle_mps; SPEED_SENSOR_WINDOW],
        }
    }
    /// The speeds at the start of tick `tick`.
    pub fn record(&mut self, tick: u64, v: Speeds) {
        let slot = (tick as usize) % SPEED_SENSOR_WINDOW;
        self.engine[slot] = v.engine_rad_s;
        self.wheel[slot] = v.wheel_rad_s;
        self.vehicle[slot] = v.vehicle_mps;
    }
    /// What the sensors report now.
    pub fn mean(&self) -> Speeds {
        let mean =
            |v: &[f64; SPEED_SENSOR_WINDOW]| v.iter().sum::<f64>() / SPEED_SENSOR_WINDOW as f64;
        Speeds {
            engine_rad_s: mean(&self.engine),
            wheel_rad_s: mean(&self.wheel),
            vehicle_mps: mean(&self.vehicle),
        }
    }
}

pub struct PlantTask<M: PlantModel = NativeDriveline> {
    model: M,
    speed_sensors: SpeedSensors,
    scenario: DriveScenario,
    session_id: u64,
    tick: u64,
    tick_ns: u64,
    tick_s: f64,
    total_ticks: u64,
    clamp_force_n: f64,
    engine_limit_nm: Option<f64>,
    /// The model's outputs at the current tick for the inputs in effect
    /// (computed once per tick and input change: an FMU call is not free).
    now: Option<(ModelInputs, ModelOutputs)>,
    /// Why the model stopped, if it did (the run ends at that tick).
    fault: Option<ModelFault>,
    /// The actuator sample and ECU command in effect (consumption map).
    actuator_used: Consumed,
    command_used: Consumed,
}

impl PlantTask<NativeDriveline> {
    /// Start in the scenario's initial equilibrium, clutch at N_0.
    pub fn new(
        params: &DrivelineParams,
        scenario: &DriveScenario,
        session_id: u64,
    ) -> Result<Self, ParamError> {
        scenario.validate()?;
        let op = initial_point(params, scenario);
        let (driveline, _) = driveline_at(params, &op)?;
        // The start is an equilibrium only if the engine can deliver the
        // initial torque at the initial speed.
        let speed = driveline.state().engine_speed_rad_s();
        let start = engine::delivered_torque(&params.engine, op.engine_torque_nm, speed);
        if start.limit != EngineLimit::None {
            return Err(ParamError::new(
                "scenario.engine_torque",
                format!(
                    "the initial {} Nm is outside the engine's envelope at the initial {:.0} rpm ({:?}: {:.1} Nm)",
                    op.engine_torque_nm,
                    speed * 30.0 / std::f64::consts::PI,
                    start.limit,
                    start.torque_nm
                ),
            ));
        }
        let model = NativeDriveline {
            driveline,
            engine: params.engine.clone(),
        };
        Ok(Self::with_model(model, params, scenario, session_id))
    }

    pub fn driveline(&self) -> &Driveline {
        &self.model.driveline
    }
}

/// The operating point a scenario starts from: its gear, initial torque,
/// speed and gradient, the clutch at its nominal clamp force N_0.
pub fn initial_point(params: &DrivelineParams, scenario: &DriveScenario) -> OperatingPoint {
    OperatingPoint {
        gear: scenario.gear,
        engine_torque_nm: scenario.engine_torque.initial(),
        vehicle_speed_mps: scenario.initial_speed_mps,
        road_gradient_rad: scenario.road_gradient_rad,
        clamp_force_n: params.clutch.nominal_clamp_force_n,
    }
}

impl<M: PlantModel> PlantTask<M> {
    /// The task around `model`, which must already be in the scenario's
    /// initial state ([`initial_point`]).
    pub fn with_model(
        mut model: M,
        params: &DrivelineParams,
        scenario: &DriveScenario,
        session_id: u64,
    ) -> Self {
        PlantTask {
            speed_sensors: SpeedSensors::new(model.speeds()),
            model,
            total_ticks: (scenario.duration_s / params.sim.tick_s).round() as u64,
            scenario: scenario.clone(),
            session_id,
            tick: 0,
            tick_ns: hil_core::run_file::tick_ns(params.sim.tick_s),
            tick_s: params.sim.tick_s,
            clamp_force_n: params.clutch.nominal_clamp_force_n,
            engine_limit_nm: None,
            now: None,
            fault: None,
            actuator_used: Consumed::default(),
            command_used: Consumed::default(),
        }
    }

    pub fn tick(&self) -> u64 {
        self.tick
    }
    pub fn tick_ns(&self) -> u64 {
        self.tick_ns
    }
    pub fn total_ticks(&self) -> u64 {
        self.total_ticks
    }
    /// The scenario has ended, or the model stopped ([`PlantTask::fault`]).
    pub fn done(&self) -> bool {
        self.tick >= self.total_ticks || self.fault.is_some()
    }
    pub fn sim_time_ns(&self) -> u64 {
        self.tick * self.tick_ns
    }
    pub fn model(&self) -> &M {
        &self.model
    }
    /// The model, in the state the task has brought it to.
    pub fn into_model(self) -> M {
        self.model
    }
    /// Why the model stopped before the scenario's end, if it did.
    pub fn fault(&self) -> Option<&ModelFault> {
        self.fault.as_ref()
    }

    /// Clamp force applied from now on [N] (from the actuator).
    pub fn set_clamp_force(&mut self, clamp_force_n: f64) {
        self.clamp_force_n = clamp_force_n;
    }
    /// Engine-torque limit from the ECU (engine-side baseline), `None` = off.
    pub fn set_engine_limit(&mut self, limit_nm: Option<f64>) {
        self.engine_limit_nm = limit_nm;
    }

    fn sim_time_s(&self) -> f64 {
        self.sim_time_ns() as f64 * 1e-9
    }

    pub fn demand_nm(&self) -> f64 {
        self.scenario.engine_torque.at(self.sim_time_s())
    }

    /// Inputs over the current tick: the demand (or the ECU's engine-torque
    /// limit, if lower) and the clamp force, held over the tick.
    pub fn inputs(&self) -> ModelInputs {
        let demand = self.demand_nm();
        ModelInputs {
            engine_torque_request_nm: self.engine_limit_nm.map_or(demand, |l| demand.min(l)),
            clamp_force_n: self.clamp_force_n,
            road_gradient_rad: self.scenario.road_gradient_rad,
            gear: self.scenario.gear,
        }
    }

    /// The model's outputs at the current tick for the inputs in effect.
    fn outputs(&mut self) -> ModelOutputs {
        let u = self.inputs();
        match self.now {
            Some((was, o)) if was == u => o,
            _ => {
                let o = self.model.outputs(&u);
                self.now = Some((u, o));
                o
            }
        }
    }

    pub fn header(&self, plant_stamp_ns: u64, sent_ns: u64) -> Header {
        Header {
            session_id: self.session_id,
            tick: self.tick,
            sim_time_ns: self.sim_time_ns(),
            plant_stamp_ns,
            sent_ns,
            ..Default::default()
        }
    }

    /// What the ECU sees at the current tick.
    pub fn sensors(&mut self, stamp_ns: u64) -> Sensors {
        let o = self.outputs();
        let mean = self.speed_sensors.mean();
        Sensors {
            header: self.header(stamp_ns, stamp_ns),
            engine_speed_rad_s: mean.engine_rad_s,
            wheel_speed_rad_s: mean.wheel_rad_s,
            vehicle_speed_mps: mean.vehicle_mps,
            engine_torque_demand_nm: self.demand_nm(),
            engine_torque_nm: o.engine_torque_nm,
            road_gradient_rad: self.scenario.road_gradient_rad,
            gear: self.model.gear(),
            _pad: 0,
        }
    }

    /// Full state at the current tick, with the inputs applied over it.
    pub fn state(&mut self, stamp_ns: u64) -> PlantState {
        let o = self.outputs();
        // A flag the model does not provide is logged 0 (a u32 has no NaN);
        // the rig names it missing (plant-rt/fmu).
        let flag = |v: f64| u32::from(v == 1.0);
        PlantState {
            header: self.header(stamp_ns, stamp_ns),
            engine_torque_nm: o.engine_torque_nm,
            engine_speed_rad_s: o.engine_speed_rad_s,
            clutch_disc_speed_rad_s: o.clutch_disc_speed_rad_s,
            clutch_slip_speed_rad_s: o.clutch_slip_speed_rad_s,
            clutch_friction_torque_nm: o.clutch_friction_torque_nm,
            clutch_capacity_nm: o.clutch_capacity_nm,
            clamp_force_n: o.clamp_force_n,
            damper_twist_rad: o.damper_twist_rad,
            damper_torque_nm: o.damper_torque_nm,
            transmission_speed_rad_s: o.transmission_speed_rad_s,
            shaft_twist_rad: o.shaft_twist_rad,
            shaft_torque_nm: o.shaft_torque_nm,
            wheel_speed_rad_s: o.wheel_speed_rad_s,
            tire_slip: o.tire_slip,
            tire_force_n: o.tire_force_n,
            vehicle_speed_mps: o.vehicle_speed_mps,
            vehicle_accel_mps2: o.vehicle_accel_mps2,
            vehicle_position_m: o.vehicle_position_m,
            clutch_work_j: o.clutch_work_j,
            clutch_slip_angle_rad: o.clutch_slip_angle_rad,
            clutch_stuck: flag(o.clutch_stuck),
            backlash_contact: flag(o.backlash_contact),
            overrun: 0,
            _pad: 0,
            actuator_used: self.actuator_used,
            command_used: self.command_used,
        }
    }

    /// Integrate over the current tick and move to the next. Allocation-free
    /// (a model fault allocates its message once, and ends the run).
    pub fn advance(&mut self) {
        let u = self.inputs();
        let t = self.sim_time_s();
        self.now = None;
        if let Err(fault) = self.model.step(&u, t, self.tick_s) {
            self.fault = Some(fault);
            return;
        }
        self.tick += 1;
        self.speed_sensors.record(self.tick, self.model.speeds());
    }
}

impl<M: PlantModel> Task for PlantTask<M> {
    type Sample = Sensors;
    type Inputs = PlantIn;
    type Outputs = PlantOut;
    const KIND: TaskId = TaskId::Plant;

    /// The sensors of the current tick (before this tick's inputs apply).
    fn sample(&mut self, _tick: u64, stamp_ns: u64) -> Sensors {
        self.sensors(stamp_ns)
    }

    /// Applies what arrived, records the state over the tick, integrates.
    /// The plant integrates exactly one tick per step: it keeps its own tick
    /// count (in realtime a skipped cycle is simulated time the plant lags).
    fn step(&mut self, _tick: u64, inputs: &PlantIn, stamp_ns: u64) -> PlantOut {
        if let Some(d) = inputs.actuator {
            self.set_clamp_force(d.value.clamp_force_n);
            self.actuator_used = Consumed::of(&d.value.header);
        }
        if let Some(d) = inputs.command {
            let c = d.value;
            self.command_used = Consumed::of(&c.header);
            self.set_engine_limit((c.engine_limit_active == 1).then_some(c.engine_torque_limit_nm));
        }
        let state = self.state(stamp_ns);
        self.advance();
        PlantOut { state }
    }

    fn done(&self) -> bool {
        PlantTask::done(self)
    }

    fn failure(&self) -> Option<String> {
        self.fault.as_ref().map(|f| f.0.clone())
    }
}
