//! rigs (library behind the `rig` binary): scenarios and run specs, the
//! in-process reference loop, the drivability metrics, run summaries,
//! orchestration of the real processes, comparisons, sweeps and benchmarks.
//!
//! Knows processes and files; the equations live in plant-rt, the control
//! laws in controller-rt.

pub mod assess;
pub mod bench;
pub mod bench_figures;
pub mod claims;
pub mod cli;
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
pub mod paper;
pub mod pipeline;
pub mod replay;
pub mod report;
pub mod rerun_viewer;
pub mod rt_permission;
pub mod search;
pub mod spec;
pub mod suite;
pub mod summary;
pub mod trace;
pub mod ui;
pub mod utc;
pub mod whatif;
