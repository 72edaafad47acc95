//! controller-rt (library): the ECU of the paper's sections 3–4.
//!
//! Runs at 100 Hz on what a real ECU can see ([`EcuInputs`]: engine speed,
//! wheel speed, torque demand, delivered engine torque, road gradient) — the
//! plant's internals are not reachable from here by construction. From the
//! wheel-speed sensor it estimates the wheel acceleration, detects tip-in /
//! tip-out from the torque-demand rate (§3.1), computes the desired
//! acceleration with eq. 41 (coefficients from the simplified model of §2.6,
//! computed from the calibration parameters), turns a clutch-torque limit
//! into a clamp force with eq. 36, and hands the clamp force back to nominal
//! once the transient is over.
//!
//! Pure: no I/O, no clocks (time comes in with the inputs), no allocation in
//! [`Ecu::step`].
//!
//! The control laws are one type each behind [`laws::Law`], found by name
//! in [`laws::REGISTRY`]; the ECU around them (`ecu`) is the same for all.

pub mod calibration;
pub mod ecu;
pub mod inputs;
pub mod laws;
pub mod params;
pub mod shaper;
pub mod variants;

pub use calibration::Calibration;
pub use ecu::{Ecu, EcuMode, EcuOutput};
pub use inputs::EcuInputs;
pub use laws::ControllerKind;
pub use params::{ControllerParams, EcuPhases, Eq36Friction, RuleBand, RIG_ADDITIONS};
pub use variants::{resolve_controller, Variant, VARIANTS};

/// `run.json` as the ECU process reads it: the drive (gear), the driveline
/// parameters (its calibration) and its own `controller_params`; `Timing` is
/// the transport's timing section (`hil_bus::config::TimingSpec`).
pub type ControllerRun<Timing> = hil_core::run_file::RunFile<
    driveline::DriveScenario,
    driveline::DrivelineParams,
    ControllerParams,
    hil_core::run_file::IgnoredAny,
    Timing,
>;

/// The ECU as a task speaking the bus's message types.
pub mod task {
    use crate::{ControllerKind, ControllerParams, Ecu, EcuInputs};
    use driveline::DrivelineParams;
    use hil_core::msg::{ClutchCommand, Consumed, ControllerState, Sensors};
    use hil_core::schedule::{ControllerIn, ControllerOut, Task};
    use hil_core::topology::TaskId;

    pub struct ControllerTask {
        ecu: Ecu,
        /// Plant tick [ns]: the ECU's own time is its step's tick × this.
        tick_ns: u64,
        /// ECU period in plant ticks.
        period_ticks: u64,
    }

    impl ControllerTask {
        pub fn new(
            kind: ControllerKind,
            p: &ControllerParams,
            plant: &DrivelineParams,
            gear: u32,
        ) -> Result<Self, hil_core::error::FieldError> {
            let period_ticks = p.period_ticks(plant.sim.tick_s)?;
            Ok(ControllerTask {
                ecu: Ecu::new(kind, p, plant, gear)?,
                tick_ns: hil_core::run_file::tick_ns(plant.sim.tick_s),
                period_ticks,
            })
        }

        /// The ECU's period in plant ticks (`controller.period_ms` / tick).
        pub fn period_ticks(&self) -> u64 {
            self.period_ticks
        }

        /// The command while no sensor sample has arrived yet: hold N_0
        /// (keeps the actuator's watchdog fed; nothing to control yet).
        pub fn hold(&self, header: hil_core::msg::Header) -> ClutchCommand {
            ClutchCommand {
                header,
                clamp_force_cmd_n: self.ecu.nominal_clamp_force_n(),
                engine_torque_limit_nm: 0.0,
                engine_limit_active: 0,
                _pad: 0,
                sensors_used: Consumed::default(),
            }
        }

        /// One ECU step, at plant tick `tick`, on a sensor sample. The
        /// outputs carry the tick of the step and the plant stamp of the
        /// sample (the origin of the sensor-to-actuation latency).
        pub fn step_on(
            &mut self,
            tick: u64,
            sensors: &Sensors,
            sent_ns: u64,
        ) -> (ClutchCommand, ControllerState) {
            let ecu_time_ns = tick * self.tick_ns;
            let out = self
                .ecu
                .step(&EcuInputs::from_sensors(sensors, ecu_time_ns as f64 * 1e-9));
            let mut header = sensors.header;
            header.tick = tick;
            header.sim_time_ns = ecu_time_ns;
            header.sent_ns = sent_ns;
            let limit = out.engine_torque_limit_nm;
            (
                ClutchCommand {
                    header,
                    clamp_force_cmd_n: out.clamp_force_cmd_n,
                    engine_torque_limit_nm: limit.unwrap_or(0.0),
                    engine_limit_active: limit.is_some() as u32,
                    _pad: 0,
                    sensors_used: Consumed::of(&sensors.header),
                },
                ControllerState {
                    header,
                    desired_accel_mps2: out.desired_accel_mps2,
                    measured_accel_mps2: out.measured_accel_mps2,
                    gain: out.gain,
                    clutch_torque_limit_nm: out.clutch_torque_limit_nm,
                    clamp_force_cmd_n: out.clamp_force_cmd_n,
                    engine_torque_limit_nm: limit.unwrap_or(0.0),
                    mode: out.mode as u32,
                    overrun: 0,
                    sensor_tick: sensors.header.tick,
                    repeated_samples: out.repeated_samples,
                    late_samples: out.late_samples,
                },
            )
        }
    }

    impl Task for ControllerTask {
        type Sample = ();
        type Inputs = ControllerIn;
        type Outputs = ControllerOut;
        const KIND: TaskId = TaskId::Controller;

        fn sample(&mut self, _tick: u64, _stamp_ns: u64) {}

        /// Steps on the newest sensor sample held; until one has arrived it
        /// holds N_0 (keeps the actuator's watchdog fed).
        fn step(&mut self, tick: u64, inputs: &ControllerIn, stamp_ns: u64) -> ControllerOut {
            match inputs.sensors {
                Some(d) => {
                    let (command, state) = self.step_on(tick, &d.value, stamp_ns);
                    ControllerOut {
                        command,
                        state: Some(state),
                    }
                }
                None => ControllerOut {
                    command: self.hold(hil_core::msg::Header {
                        sent_ns: stamp_ns,
                        ..inputs.now
                    }),
                    state: None,
                },
            }
        }
    }
}
