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

pub mod controllers;

pub use controllers::{ControllerKind, ControllerParams, Ecu, EcuInputs, EcuMode, EcuOutput};
