//! plant-rt (library): the nonlinear dry-clutch driveline of the paper's
//! section 2 and its initial equilibrium, on the parameters, engine map and
//! linear model of the `driveline` crate (re-exported). Pure: no I/O, no
//! IPC, no clocks (the `task` module speaks bus messages).
//!
//! The `plant-rt` binary (`plant-rt/process`) is the thin 1 kHz process around it.

pub mod equilibrium;
pub mod model;
pub mod plant_model;
// The shared vehicle description lives in the `driveline` crate (the ECU
// uses it without the plant); re-exported so `plant_rt::params` etc. work.
pub use driveline::{engine, linear, params, scenario};

pub use equilibrium::{driveline_at, Equilibrium, OperatingPoint};
pub use linear::SimplifiedModel;
pub use model::{sliding_mu, Driveline, DrivelineState, PlantInputs, PlantOutputs};
pub use params::{DrivelineParams, ParamError};
pub use scenario::{DriveScenario, TorqueProfile};
pub mod task;
pub use plant_model::{ModelFault, ModelInputs, ModelOutputs, NativeDriveline, PlantModel, Speeds};
pub use task::{initial_point, PlantTask, SpeedSensors, SPEED_SENSOR_WINDOW};

/// `run.json` as the plant process reads it: the drive, the driveline
/// parameters and the ECU period (the tick schedule); `Timing` is the
/// transport's timing section (`hil_bus::config::TimingSpec`).
pub type PlantRun<Timing> = hil_core::run_file::RunFile<
    DriveScenario,
    DrivelineParams,
    hil_core::run_file::EcuPeriod,
    hil_core::run_file::IgnoredAny,
    Timing,
>;
