//! FMI for the plant (issue: the validated driveline for the users' own
//! tools, and a user's FMU as the rig's plant).
//!
//! - [`export`]: the rig's driveline as an FMI 2.0 co-simulation FMU. The
//!   model is [`export::instance::Instance`] (pure Rust, tested here); the C
//!   ABI is the `driveline-fmu` cdylib; `rig fmu export` writes the archive.
//! - [`import`]: an FMI 2.0 co-simulation FMU as the plant's model
//!   ([`plant_rt::PlantModel`]), through the `fmi` crate, mapped onto the
//!   rig's signals ([`signals`]), checked before the run.

pub mod export;
pub mod import;
pub mod params;
pub mod plant;
pub mod signals;

pub use plant::{plant_task, AnyPlant, PlantError};
