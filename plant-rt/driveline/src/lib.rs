//! driveline: what the plant and the ECU both know of the vehicle, and
//! nothing of its state — the parameters (`params/driveline.toml`: paper
//! Tables 2–3, overrides, validation), the engine's torque envelope, the
//! simplified linear model of section 2.6 (eq. 37–41) and the drive
//! scenario (torque profile). Pure: no I/O besides parsing, no IPC, no clocks.
//!
//! The ECU (`controller-rt`) calibrates itself from this crate alone, so it
//! cannot reach the plant's model or state; `plant-rt` adds the nonlinear
//! driveline on top and re-exports these modules.

pub mod engine;
pub mod linear;
pub mod params;
pub mod scenario;

pub use linear::SimplifiedModel;
pub use params::{DrivelineParams, ParamError};
pub use scenario::{DriveScenario, TorqueProfile};
