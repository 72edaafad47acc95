//! One instance of the exported driveline FMU, in Rust: the variables'
//! values, the FMI 2.0 co-simulation life cycle (instantiated →
//! initialization → stepping → terminated) and the step. The C ABI
//! (`plant-rt/fmu/cdylib`) only converts pointers and status codes.
//!
//! The plant is the one `rig run` steps: [`NativeDriveline`] (the engine's
//! envelope, then the driveline), started in the same equilibrium
//! (`PlantTask::new`, so the same checks), one `sim.tick_s` tick at a time,
//! with the same speed sensors. With the actuator inside
//! ([`Variant::WithActuator`]), the rig's `ClutchActuator` steps first in
//! each tick and its clamp force acts over that tick, as the rig's
//! zero-lag actuator → plant link has it.

use actuator_model::{ActuatorParams, ClutchActuator};
use plant_rt::{
    DriveScenario, ModelInputs, ModelOutputs, NativeDriveline, PlantModel, PlantTask, SpeedSensors,
    TorqueProfile,
};

use super::variables::{actuator_defaults, variables, Role, Type, Variable, Variant};
use crate::params::{self, Param, Value};
use crate::signals::{Input, INPUTS, OUTPUTS};

/// Where an instance is in its life cycle.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    Instantiated,
    Initialization,
    Stepping,
    Terminated,
    /// A step failed; only reset or free may follow.
    Failed,
}

/// A refused call: the message the FMU logs.
pub type Refusal = String;

#[derive(Debug, Clone)]
pub struct Instance {
    variant: Variant,
    vars: Vec<Variable>,
    params: Vec<Param>,
    /// The actuator's parameters ([`Variant::WithActuator`]; else empty).
    actuator_params: Vec<Param>,
    initial_speed_given: bool,
    initial_speed_mps: f64,
    /// `INPUTS` in order: demand [Nm], clamp force [N] (its command, with
    /// the actuator inside), gradient [rad], gear.
    inputs: [f64; 4],
    /// Simulated time at the start [s] (the experiment's start time).
    start_s: f64,
    phase: Phase,
    running: Option<Running>,
}

#[derive(Debug, Clone)]
struct Running {
    model: NativeDriveline,
    sensors: SpeedSensors,
    tick: u64,
    tick_s: f64,
    gear: u32,
    /// The actuator ([`Variant::WithActuator`]) as it stands before this tick.
    actuator: Option<ClutchActuator>,
    /// This tick's applied clamp force for a command (the actuator stepped
    /// on a copy: outputs are read before the step).
    applied: Option<(f64, f64)>,
    now: Option<(ModelInputs, ModelOutputs)>,
}

impl Running {
    /// The actuator's clock at this tick, as the rig's actuator task keeps
    /// it: the tick in whole nanoseconds.
    fn actuator_now_s(&self) -> f64 {
        (self.tick * hil_core::run_file::tick_ns(self.tick_s)) as f64 * 1e-9
    }
}

impl Default for Instance {
    fn default() -> Self {
        Self::new()
    }
}

impl Instance {
    /// A fresh instance of the driveline with the shipped parameters as its
    /// start values.
    pub fn new() -> Self {
        Self::of(Variant::Plant)
    }

    /// A fresh instance of `variant`.
    pub fn of(variant: Variant) -> Self {
        let defaults = plant_rt::DrivelineParams::default();
        let vars = variables(&defaults, variant);
        let mut inputs = [0.0; 4];
        for v in &vars {
            if let (Role::Input(i), Some(start)) = (v.role, &v.start) {
                inputs[i] = start.parse().expect("input starts are numbers");
            }
        }
        let actuator_params = match variant {
            Variant::Plant => Vec::new(),
            Variant::WithActuator => {
                params::flatten_section("actuator", &actuator_defaults(&defaults))
            }
        };
        Instance {
            variant,
            params: params::flatten(&defaults),
            actuator_params,
            vars,
            initial_speed_given: false,
            initial_speed_mps: 10.0,
            inputs,
            start_s: 0.0,
            phase: Phase::Instantiated,
            running: None,
        }
    }

    /// A fresh instance for the FMU whose GUID (or instantiation token) is
    /// `token`: either variant, as the model description names it.
    pub fn for_token(token: &str) -> Result<Self, Refusal> {
        let known = [Variant::Plant, Variant::WithActuator].map(Instance::of);
        let guids: Vec<String> = known.iter().map(Instance::guid).collect();
        known
            .into_iter()
            .find(|i| i.guid() == token)
            .ok_or_else(|| {
                format!(
                    "GUID/instantiation token {token} is none of this binary's ({}): another model description",
                    guids.join(", ")
                )
            })
    }

    /// The interface's GUID (what the model description names).
    pub fn guid(&self) -> String {
        super::variables::guid(&self.vars)
    }

    pub fn phase(&self) -> Phase {
        self.phase
    }

    /// The experiment's start time [s]: the plant starts there in its
    /// equilibrium (the model itself has no clock; it counts ticks).
    pub fn start_at(&mut self, start_s: f64) -> Result<(), Refusal> {
        self.expect(&[Phase::Instantiated], "setting the start time")?;
        if !start_s.is_finite() {
            return Err(format!("startTime must be finite, got {start_s}"));
        }
        self.start_s = start_s;
        Ok(())
    }

    /// Simulated time now [s]: the start plus the ticks stepped.
    pub fn time_s(&self) -> f64 {
        self.start_s
            + self
                .running
                .as_ref()
                .map_or(0.0, |r| r.tick as f64 * r.tick_s)
    }

    pub fn enter_initialization(&mut self) -> Result<(), Refusal> {
        self.expect(&[Phase::Instantiated], "fmi2EnterInitializationMode")?;
        self.phase = Phase::Initialization;
        Ok(())
    }

    pub fn exit_initialization(&mut self) -> Result<(), Refusal> {
        self.expect(&[Phase::Initialization], "fmi2ExitInitializationMode")?;
        self.running()?;
        self.phase = Phase::Stepping;
        Ok(())
    }

    pub fn terminate(&mut self) -> Result<(), Refusal> {
        self.expect(&[Phase::Stepping, Phase::Failed], "fmi2Terminate")?;
        self.phase = Phase::Terminated;
        Ok(())
    }

    /// Back to the state after instantiation (start values).
    pub fn reset(&mut self) {
        *self = Instance::of(self.variant);
    }

    fn expect(&self, phases: &[Phase], call: &str) -> Result<(), Refusal> {
        if phases.contains(&self.phase) {
            Ok(())
        } else {
            Err(format!("{call} is not allowed in phase {:?}", self.phase))
        }
    }

    fn variable(&self, vr: u32, ty: Type) -> Result<&Variable, Refusal> {
        // The table is sorted by value reference.
        let i = self
            .vars
            .binary_search_by_key(&vr, |v| v.vr)
            .map_err(|_| format!("no variable has value reference {vr}"))?;
        let v = &self.vars[i];
        if v.ty != ty {
            return Err(format!("{} is {:?}, not {ty:?}", v.name, v.ty));
        }
        Ok(v)
    }

    /// The model, built from the parameters and inputs on first need (in
    /// initialization mode, a set invalidates it).
    fn running(&mut self) -> Result<&mut Running, Refusal> {
        if self.running.is_none() {
            if self.phase == Phase::Instantiated {
                return Err("outputs exist from fmi2EnterInitializationMode on".into());
            }
            self.running = Some(self.build()?);
        }
        Ok(self.running.as_mut().expect("just built"))
    }

    fn build(&self) -> Result<Running, Refusal> {
        let p = params::unflatten(&self.params).map_err(|e| format!("parameter {e}"))?;
        let gear = self.inputs[3];
        if !(gear >= 1.0 && gear.fract() == 0.0) {
            return Err(format!("gear must be a positive integer, got {gear}"));
        }
        let scenario = DriveScenario {
            gear: gear as u32,
            duration_s: 3600.0,
            initial_speed_mps: self.initial_speed_given.then_some(self.initial_speed_mps),
            road_gradient_rad: self.inputs[2],
            engine_torque: TorqueProfile(vec![[0.0, self.inputs[0]]]),
        };
        // The rig's own start: the equilibrium and its checks, at the clamp
        // force input (the parameter N_0 only names the rig's start; the
        // driveline does not read it).
        let mut p_start = p.clone();
        if self.variant == Variant::Plant {
            p_start.clutch.nominal_clamp_force_n = self.inputs[1];
        }
        let task = PlantTask::new(&p_start, &scenario, 0).map_err(|e| {
            let key = e
                .key
                .strip_prefix("scenario.")
                .unwrap_or(&e.key)
                .to_string();
            format!("initial state: {key}: {}", e.reason)
        })?;
        let mut model = task.into_model();
        let actuator = match self.variant {
            Variant::Plant => None,
            Variant::WithActuator => Some(self.actuator(&p)?),
        };
        Ok(Running {
            sensors: SpeedSensors::new(model.speeds()),
            model,
            tick: 0,
            tick_s: p.sim.tick_s,
            gear: gear as u32,
            actuator,
            applied: None,
            now: None,
        })
    }

    /// The rig's actuator from the parameters, engaged at N_0 as the rig's
    /// starts (its tick must be the plant's).
    fn actuator(&self, p: &plant_rt::DrivelineParams) -> Result<ClutchActuator, Refusal> {
        let a: ActuatorParams =
            params::unflatten_section("actuator", &actuator_defaults(p), &self.actuator_params)
                .map_err(|e| format!("parameter {e}"))?;
        if (a.tick_s - p.sim.tick_s).abs() > 1e-12 {
            return Err(format!(
                "parameter actuator.tick_s: must equal sim.tick_s ({} s), got {}",
                p.sim.tick_s, a.tick_s
            ));
        }
        let n0 = p.clutch.nominal_clamp_force_n;
        ClutchActuator::new(&a, n0, n0).map_err(|e| format!("parameter actuator.{e}"))
    }

    /// The inputs over this tick with `clamp_force_n` applied.
    fn model_inputs_with(&self, clamp_force_n: f64) -> ModelInputs {
        ModelInputs {
            engine_torque_request_nm: self.inputs[0],
            clamp_force_n,
            road_gradient_rad: self.inputs[2],
            gear: self.inputs[3] as u32,
        }
    }

    /// The clamp force over this tick: the input, or what the actuator
    /// applies for the command (stepped on a copy, cached per command).
    fn clamp_now(&mut self) -> Result<f64, Refusal> {
        let cmd = self.inputs[1];
        let r = self.running()?;
        let Some(actuator) = &r.actuator else {
            return Ok(cmd);
        };
        if let Some((was, applied)) = r.applied {
            if was == cmd {
                return Ok(applied);
            }
        }
        let now = r.actuator_now_s();
        let mut a = actuator.clone();
        a.command(cmd, now);
        let applied = a.step(now).clamp_force_n;
        r.applied = Some((cmd, applied));
        Ok(applied)
    }

    fn outputs(&mut self) -> Result<ModelOutputs, Refusal> {
        let clamp = self.clamp_now()?;
        let u = self.model_inputs_with(clamp);
        let r = self.running()?;
        Ok(match r.now {
            Some((was, o)) if was == u => o,
            _ => {
                let o = r.model.outputs(&u);
                r.now = Some((u, o));
                o
            }
        })
    }

    /// Before initialization ends, a set may change the start: rebuild then.
    fn changed_start(&mut self) {
        if self.phase != Phase::Stepping {
            self.running = None;
        }
    }

    fn settable(&self, v: &Variable) -> Result<(), Refusal> {
        let before_run = matches!(self.phase, Phase::Instantiated | Phase::Initialization);
        match v.role {
            Role::Input(_)
                if matches!(
                    self.phase,
                    Phase::Stepping | Phase::Instantiated | Phase::Initialization
                ) =>
            {
                Ok(())
            }
            Role::Param(_)
            | Role::ActuatorParam(_)
            | Role::InitialSpeed
            | Role::InitialSpeedGiven
                if before_run =>
            {
                Ok(())
            }
            Role::Output(_) | Role::Sensor(_) | Role::AppliedClampForce => {
                Err(format!("{} is an output", v.name))
            }
            _ => Err(format!(
                "{} cannot be set in phase {:?}",
                v.name, self.phase
            )),
        }
    }

    pub fn get_real(&mut self, vr: u32) -> Result<f64, Refusal> {
        let role = self.variable(vr, Type::Real)?.role;
        Ok(match role {
            Role::Input(i) => self.inputs[i],
            Role::Output(i) => (OUTPUTS[i].what.0)(&self.outputs()?),
            Role::Sensor(i) => {
                let m = self.running()?.sensors.mean();
                [m.engine_rad_s, m.wheel_rad_s, m.vehicle_mps][i]
            }
            Role::InitialSpeed => self.initial_speed_mps,
            Role::AppliedClampForce => self.clamp_now()?,
            Role::Param(i) => match self.params[i].value {
                Value::Real(x) => x,
                _ => unreachable!("typed by the table"),
            },
            Role::ActuatorParam(i) => match self.actuator_params[i].value {
                Value::Real(x) => x,
                _ => unreachable!("typed by the table"),
            },
            Role::InitialSpeedGiven => unreachable!("typed by the table"),
        })
    }

    pub fn set_real(&mut self, vr: u32, x: f64) -> Result<(), Refusal> {
        let v = self.variable(vr, Type::Real)?;
        self.settable(v)?;
        if !x.is_finite() {
            return Err(format!("{} must be finite, got {x}", v.name));
        }
        match v.role {
            Role::Input(i) => self.inputs[i] = x,
            Role::InitialSpeed => self.initial_speed_mps = x,
            Role::Param(i) => self.params[i].value = Value::Real(x),
            Role::ActuatorParam(i) => self.actuator_params[i].value = Value::Real(x),
            _ => unreachable!("settable"),
        }
        self.changed_start();
        Ok(())
    }

    pub fn get_integer(&mut self, vr: u32) -> Result<i32, Refusal> {
        let v = self.variable(vr, Type::Integer)?;
        Ok(match v.role {
            Role::Input(i) => self.inputs[i] as i32,
            Role::Param(i) => match self.params[i].value {
                Value::Integer(n) => n as i32,
                _ => unreachable!("typed by the table"),
            },
            _ => unreachable!("typed by the table"),
        })
    }

    pub fn set_integer(&mut self, vr: u32, n: i32) -> Result<(), Refusal> {
        let v = self.variable(vr, Type::Integer)?;
        self.settable(v)?;
        if let Role::Input(i) = v.role {
            let started = !matches!(self.phase, Phase::Instantiated | Phase::Initialization);
            if INPUTS[i].what == Input::Gear && started && f64::from(n) != self.inputs[i] {
                return Err(format!(
                    "{} is read at initialization (the driveline has no gearshift model): {} cannot become {n}",
                    v.name, self.inputs[i]
                ));
            }
        }
        match v.role {
            Role::Input(i) => self.inputs[i] = f64::from(n),
            Role::Param(i) => self.params[i].value = Value::Integer(i64::from(n)),
            _ => unreachable!("settable"),
        }
        self.changed_start();
        Ok(())
    }

    pub fn get_boolean(&mut self, vr: u32) -> Result<bool, Refusal> {
        self.variable(vr, Type::Boolean)?;
        Ok(self.initial_speed_given)
    }

    pub fn set_boolean(&mut self, vr: u32, b: bool) -> Result<(), Refusal> {
        let v = self.variable(vr, Type::Boolean)?;
        self.settable(v)?;
        self.initial_speed_given = b;
        self.changed_start();
        Ok(())
    }

    pub fn get_string(&mut self, vr: u32) -> Result<&str, Refusal> {
        let role = self.variable(vr, Type::String)?.role;
        match (role, &self.params) {
            (Role::Param(i), p) => match &p[i].value {
                Value::String(s) => Ok(s),
                _ => unreachable!("typed by the table"),
            },
            _ => unreachable!("typed by the table"),
        }
    }

    pub fn set_string(&mut self, vr: u32, s: &str) -> Result<(), Refusal> {
        let v = self.variable(vr, Type::String)?;
        self.settable(v)?;
        let Role::Param(i) = v.role else {
            unreachable!("settable")
        };
        self.params[i].value = Value::String(s.to_string());
        self.changed_start();
        Ok(())
    }

    /// Integrates `[t, t + h]`: `h` must be a whole number of `sim.tick_s`
    /// ticks (the plant's fixed step), inputs held.
    pub fn do_step(&mut self, t: f64, h: f64) -> Result<(), Refusal> {
        self.expect(&[Phase::Stepping], "doStep")?;
        let r = self.step_over(t, h);
        if r.is_err() {
            self.phase = Phase::Failed;
        }
        r
    }

    fn step_over(&mut self, _t: f64, h: f64) -> Result<(), Refusal> {
        let cmd = self.inputs[1];
        let mut u = self.model_inputs_with(cmd);
        let r = self.running()?;
        if r.gear != u.gear {
            return Err("gear changed after initialization".into());
        }
        let n = (h / r.tick_s).round();
        if !(n >= 1.0 && (n * r.tick_s - h).abs() <= 1e-9 * h.abs().max(r.tick_s)) {
            return Err(format!(
                "communicationStepSize {h} s is not a whole number of the plant's {} s ticks",
                r.tick_s
            ));
        }
        for _ in 0..n as u64 {
            let t = r.tick as f64 * r.tick_s;
            let now = r.actuator_now_s();
            if let Some(a) = &mut r.actuator {
                a.command(cmd, now);
                u.clamp_force_n = a.step(now).clamp_force_n;
            }
            r.model.step(&u, t, r.tick_s).map_err(|e| e.0)?;
            r.tick += 1;
            r.sensors.record(r.tick, r.model.speeds());
        }
        r.now = None;
        r.applied = None;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn vr(name: &str) -> u32 {
        Instance::new()
            .vars
            .iter()
            .find(|v| v.name == name)
            .unwrap()
            .vr
    }

    /// A 1 s tip-in from steady cruise: 10 → 90 Nm at 0.2 s.
    fn tip_in_1s() -> DriveScenario {
        DriveScenario {
            gear: 2,
            duration_s: 1.0,
            initial_speed_mps: None,
            road_gradient_rad: 0.0,
            engine_torque: TorqueProfile(vec![[0.2, 10.0], [0.3, 90.0]]),
        }
    }

    #[test]
    fn steps_as_the_rigs_plant_task_does() {
        // A 1 s tip-in through the instance and through PlantTask: equal bits.
        let params = plant_rt::DrivelineParams::default();
        let scenario = tip_in_1s();
        let mut task = PlantTask::new(&params, &scenario, 0).unwrap();
        let mut fmu = Instance::new();
        fmu.set_real(vr("engine_torque_demand"), 10.0).unwrap();
        fmu.enter_initialization().unwrap();
        fmu.exit_initialization().unwrap();
        for k in 0..1000 {
            let want = task.state(0);
            let sensors = task.sensors(0);
            fmu.set_real(vr("engine_torque_demand"), task.demand_nm())
                .unwrap();
            assert_eq!(
                fmu.get_real(vr("vehicle_accel")).unwrap(),
                want.vehicle_accel_mps2,
                "tick {k}"
            );
            assert_eq!(
                fmu.get_real(vr("clutch_slip_speed")).unwrap(),
                want.clutch_slip_speed_rad_s
            );
            assert_eq!(
                fmu.get_real(vr("sensor_engine_speed")).unwrap(),
                sensors.engine_speed_rad_s
            );
            task.advance();
            fmu.do_step(k as f64 * 1e-3, 1e-3).unwrap();
        }
    }

    #[test]
    fn with_the_actuator_it_steps_as_the_rigs_actuator_then_plant() {
        use actuator_model::task::ActuatorTask;
        let params = plant_rt::DrivelineParams::default();
        let n0 = params.clutch.nominal_clamp_force_n;
        let scenario = tip_in_1s();
        let mut plant = PlantTask::new(&params, &scenario, 0).unwrap();
        let mut actuator = ActuatorTask::new(&actuator_defaults(&params), n0).unwrap();
        let mut fmu = Instance::of(Variant::WithActuator);
        let vr = |name: &str| fmu.vars.iter().find(|v| v.name == name).unwrap().vr;
        let (demand, cmd_vr) = (vr("engine_torque_demand"), vr("clamp_force_cmd"));
        let (applied, friction) = (vr("clamp_force"), vr("clutch_friction_torque"));
        fmu.set_real(demand, 10.0).unwrap();
        fmu.enter_initialization().unwrap();
        fmu.exit_initialization().unwrap();
        for k in 0..1000u64 {
            // An ECU's command: released to 800 N from 0.25 s, back at 0.6 s.
            let cmd = if (250..600).contains(&k) { 800.0 } else { n0 };
            // The rig: the command delivered, the actuator steps, its force
            // acts over this tick (the zero-lag actuator → plant link).
            let command = hil_core::msg::ClutchCommand {
                clamp_force_cmd_n: cmd,
                ..Default::default()
            };
            actuator.on_command(&command, k);
            let a = actuator.step_at(k, None, 0, 0);
            plant.set_clamp_force(a.clamp_force_n);
            let want = plant.state(0);
            fmu.set_real(demand, plant.demand_nm()).unwrap();
            fmu.set_real(cmd_vr, cmd).unwrap();
            assert_eq!(fmu.get_real(applied).unwrap(), a.clamp_force_n, "tick {k}");
            assert_eq!(
                fmu.get_real(friction).unwrap(),
                want.clutch_friction_torque_nm,
                "tick {k}"
            );
            plant.advance();
            fmu.do_step(k as f64 * 1e-3, 1e-3).unwrap();
        }
        // The release did slip the clutch (the comparison saw dynamics).
        assert!(plant.driveline().state().clutch_work_j() > 1.0);
    }

    #[test]
    fn the_life_cycle_and_the_step_are_checked() {
        let mut fmu = Instance::new();
        assert!(fmu.get_real(vr("vehicle_accel")).is_err());
        assert!(fmu.do_step(0.0, 1e-3).is_err());
        fmu.enter_initialization().unwrap();
        fmu.exit_initialization().unwrap();
        fmu.do_step(0.0, 10e-3).unwrap();
        assert_eq!(fmu.time_s(), 10e-3);
        assert!(fmu.set_real(vr("clutch.mu_slip"), 0.3).is_err());
        // The gear may be set again, not changed.
        fmu.set_integer(vr("gear"), 2).unwrap();
        let e = fmu.set_integer(vr("gear"), 3).unwrap_err();
        assert!(e.contains("initialization"), "{e}");
        let e = fmu.set_real(vr("vehicle_accel"), 1.0).unwrap_err();
        assert!(e.contains("output"), "{e}");
        // A step of no whole number of ticks is refused, and ends the instance.
        let e = fmu.do_step(0.01, 1.5e-3).unwrap_err();
        assert!(e.contains("whole number"), "{e}");
        assert_eq!(fmu.phase(), Phase::Failed);
        assert!(fmu.do_step(0.01, 1e-3).is_err());
    }

    #[test]
    fn a_bad_parameter_is_refused_at_initialization_naming_it() {
        let mut fmu = Instance::new();
        fmu.set_real(vr("clutch.mu_slip"), -1.0).unwrap();
        fmu.enter_initialization().unwrap();
        assert!(fmu
            .exit_initialization()
            .unwrap_err()
            .contains("clutch.mu_slip"));
    }
}
