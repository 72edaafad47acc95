//! plant-rt (library): the nonlinear dry-clutch driveline of the paper's
//! section 2, its parameters, its initial equilibrium and the simplified
//! linear model of section 2.6. Pure: no I/O, no IPC, no clocks.
//!
//! The `plant-rt` binary (src/main.rs) is the thin 1 kHz process around it.

pub mod engine;
pub mod equilibrium;
pub mod linear;
pub mod model;
pub mod params;
pub mod scenario;

pub use equilibrium::{driveline_at, Equilibrium, OperatingPoint};
pub use linear::SimplifiedModel;
pub use model::{Driveline, DrivelineState, PlantInputs, PlantOutputs};
pub use params::{DrivelineParams, ParamError};
pub use scenario::{DriveScenario, TorqueProfile};
pub mod task;
pub use task::PlantTask;
