//! rig-tools: the commands made of many runs, over [`rig_run`] — `rig
//! bench` (the timing floor and the full rig measured in one run), `rig
//! test` (HIL test suites and their reports), `rig paper` (the paper's
//! section 4 reproduced) and `rig search` (falsification). No command
//! line: that is the `rig` binary's.

pub mod bench;
pub mod bench_figures;
pub mod paper;
pub mod search;
pub mod suite;
