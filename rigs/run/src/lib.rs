//! rig-run: one run of the rig, from a scenario to its files — scenarios
//! and run specs, the in-process loop, the real processes orchestrated,
//! the recording read back, metrics, assessments, summaries, exports,
//! replay, and the run pipeline ([`pipeline`]) every command runs through.
//! Its modules form layers (ARCHITECTURE.md; `rigs/tests/layers.rs`).
//!
//! Knows processes and files; the equations live in plant-rt, the control
//! laws in controller-rt. No command line: that is the `rig` binary's.

pub mod assess;
pub mod claims;
pub mod cpu_placement;
pub mod envelope;
pub mod error;
pub mod expect;
pub mod export;
pub mod external;
pub mod host_noise;
pub mod inprocess;
pub mod links;
pub mod metrics;
pub mod orchestrate;
pub mod pipeline;
pub mod read_back;
pub mod replay;
pub mod replay_command;
pub mod report;
pub mod rerun_viewer;
pub mod rt_permission;
pub mod spec;
pub mod summary;
pub mod trace;
pub mod ui;
pub mod utc;
pub mod whatif;
