//! The plant as a task (copper-rs style): the driveline plus the scenario it
//! plays, speaking the bus's message types. Used unchanged by the plant-rt
//! process and by the rig's in-process loop, so both step identically.
//! No I/O and no clocks here: timestamps are passed in.

use hil_core::msg::{Consumed, Header, PlantState, ProcessKind, Sensors};
use hil_core::schedule::{PlantIn, PlantOut, Task};

use crate::engine::{self, EngineLimit};
use crate::equilibrium::{driveline_at, OperatingPoint};
use crate::model::{Driveline, PlantInputs};
use crate::params::{DrivelineParams, ParamError};
use crate::scenario::DriveScenario;

/// Speed sensors report the mean speed over this many ticks (10 ms), as a
/// tooth-counting wheel-speed sensor does over the ECU's sample interval.
/// This is also the anti-aliasing the 100 Hz ECU needs: the driveline has
/// lightly damped modes near and above its 50 Hz Nyquist frequency.
pub const SPEED_SENSOR_WINDOW: usize = 10;

pub struct PlantTask {
    driveline: Driveline,
    /// Speeds of the last SPEED_SENSOR_WINDOW ticks (ring): wheel, engine.
    wheel_speeds: [f64; SPEED_SENSOR_WINDOW],
    engine_speeds: [f64; SPEED_SENSOR_WINDOW],
    vehicle_speeds: [f64; SPEED_SENSOR_WINDOW],
    scenario: DriveScenario,
    /// The engine's torque envelope (full load, motoring, rev limiter, idle).
    engine: crate::params::EngineParams,
    session_id: u64,
    tick: u64,
    tick_ns: u64,
    total_ticks: u64,
    clamp_force_n: f64,
    engine_limit_nm: Option<f64>,
    /// The actuator sample and ECU command in effect (consumption map).
    actuator_used: Consumed,
    command_used: Consumed,
}

impl PlantTask {
    /// Start in the scenario's initial equilibrium, clutch at N_0.
    pub fn new(
        params: &DrivelineParams,
        scenario: &DriveScenario,
        session_id: u64,
    ) -> Result<Self, ParamError> {
        scenario.validate()?;
        let clamp = params.clutch.nominal_clamp_force_n;
        let op = OperatingPoint {
            gear: scenario.gear,
            engine_torque_nm: scenario.engine_torque.initial(),
            vehicle_speed_mps: scenario.initial_speed_mps,
            road_gradient_rad: scenario.road_gradient_rad,
            clamp_force_n: clamp,
        };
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
        let tick_ns = (params.sim.tick_s * 1e9).round() as u64;
        let w = driveline.state().wheel_speed_rad_s();
        let e = driveline.state().engine_speed_rad_s();
        let v = driveline.state().vehicle_speed_mps();
        Ok(PlantTask {
            driveline,
            wheel_speeds: [w; SPEED_SENSOR_WINDOW],
            engine_speeds: [e; SPEED_SENSOR_WINDOW],
            vehicle_speeds: [v; SPEED_SENSOR_WINDOW],
            total_ticks: (scenario.duration_s / params.sim.tick_s).round() as u64,
            scenario: scenario.clone(),
            engine: params.engine.clone(),
            session_id,
            tick: 0,
            tick_ns,
            clamp_force_n: clamp,
            engine_limit_nm: None,
            actuator_used: Consumed::default(),
            command_used: Consumed::default(),
        })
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
    pub fn done(&self) -> bool {
        self.tick >= self.total_ticks
    }
    pub fn sim_time_ns(&self) -> u64 {
        self.tick * self.tick_ns
    }
    pub fn driveline(&self) -> &Driveline {
        &self.driveline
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

    /// Inputs over the current tick. The engine delivers the demand (or the
    /// ECU's engine-torque limit, if lower) within its envelope at the
    /// engine speed at the start of the tick, held over the tick like the
    /// clamp force (a sampled engine ECU).
    pub fn inputs(&self) -> PlantInputs {
        let demand = self.demand_nm();
        let request = self.engine_limit_nm.map_or(demand, |l| demand.min(l));
        let speed = self.driveline.state().engine_speed_rad_s();
        PlantInputs {
            engine_torque_nm: engine::delivered_torque(&self.engine, request, speed).torque_nm,
            clamp_force_n: self.clamp_force_n,
            road_gradient_rad: self.scenario.road_gradient_rad,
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
    pub fn sensors(&self, stamp_ns: u64) -> Sensors {
        let u = self.inputs();
        let mean =
            |v: &[f64; SPEED_SENSOR_WINDOW]| v.iter().sum::<f64>() / SPEED_SENSOR_WINDOW as f64;
        Sensors {
            header: self.header(stamp_ns, stamp_ns),
            engine_speed_rad_s: mean(&self.engine_speeds),
            wheel_speed_rad_s: mean(&self.wheel_speeds),
            vehicle_speed_mps: mean(&self.vehicle_speeds),
            engine_torque_demand_nm: self.demand_nm(),
            engine_torque_nm: u.engine_torque_nm,
            road_gradient_rad: u.road_gradient_rad,
            gear: self.driveline.gear(),
            _pad: 0,
        }
    }

    /// Full state at the current tick, with the inputs applied over it.
    pub fn state(&self, stamp_ns: u64) -> PlantState {
        let s = self.driveline.state();
        let u = self.inputs();
        let o = self.driveline.outputs(&u);
        PlantState {
            header: self.header(stamp_ns, stamp_ns),
            engine_torque_nm: u.engine_torque_nm,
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
            clutch_stuck: o.clutch_stuck as u32,
            backlash_contact: o.backlash_contact as u32,
            overrun: 0,
            _pad: 0,
            actuator_used: self.actuator_used,
            command_used: self.command_used,
        }
    }

    /// Integrate over the current tick and move to the next. Allocation-free.
    pub fn advance(&mut self) {
        let u = self.inputs();
        self.driveline.step(&u);
        self.tick += 1;
        let slot = (self.tick as usize) % SPEED_SENSOR_WINDOW;
        self.wheel_speeds[slot] = self.driveline.state().wheel_speed_rad_s();
        self.engine_speeds[slot] = self.driveline.state().engine_speed_rad_s();
        self.vehicle_speeds[slot] = self.driveline.state().vehicle_speed_mps();
    }
}

impl Task for PlantTask {
    type Sample = Sensors;
    type Inputs = PlantIn;
    type Outputs = PlantOut;
    const KIND: ProcessKind = ProcessKind::Plant;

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
}
