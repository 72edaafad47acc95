//! The measurement parts of `rig bench` (SPEC §10, §12, §13): the OS floor
//! and the raw IPC cost, measured in the same run as the full rig so that the
//! rig's numbers can be reported as ratios to them. One module per concern:
//!
//! - [`bare_loop`](mod@bare_loop): a cyclictest-like 1 kHz loop on absolute deadlines
//!   ([`PeriodicTimer`](hil_bus::rt::PeriodicTimer), optional spin tail), doing no work: its wake-up
//!   lateness is the floor any 1 kHz loop of the rig can reach here; and
//!   the 1 µs histograms every latency of the bench is kept in.
//! - [`cyclictest`](mod@cyclictest): the real `cyclictest` (rt-tests) at the same knobs, when installed.
//! - [`ipc`]: ping-pong of a [`Sensors`](hil_core::msg::Sensors) payload (the real 1 kHz
//!   message size) between this process and a child process over the
//!   iceoryx2 services of [`hil_bus::services::bench`], either event-driven
//!   (notify + blocking listener wait, as the lockstep handshake does) or
//!   busy-polling. The child side is [`pong_main`] (hidden subcommand
//!   `rig __bench-pong --instance ID --mode event|spin`).
//! - [`report`]: [`BenchReport`] / [`render_table`], the `rig bench --json`
//!   shape and the side-by-side table with the ratios.
//! - [`load`]: [`spawn_cpu_load`], busy threads for `--load N`.
//!
//! All wall-clock numbers are in µs, from HDR histograms (3 significant
//! digits). Nothing here asserts speed: on a shared 2-core VM only ratios
//! measured in the same run mean anything.

pub mod bare_loop;
pub mod cyclictest;
pub mod ipc;
pub mod load;
pub mod remote;
pub mod report;

pub use bare_loop::{
    bare_loop, bare_loop_beside, histogram_from_hdr, histogram_from_us, histogram_percentiles,
    BareLoopResult, BesideWindow, HistogramUs, BARE_LOOP_PERIOD_NS,
};
pub use cyclictest::{cyclictest, parse_cyclictest_json, CyclictestResult, CYCLICTEST_HIST_MAX_US};
pub use ipc::{
    ipc_roundtrip, ipc_roundtrip_rt, ipc_roundtrip_with, pong_command, pong_main, pong_main_with,
    roundtrip_knobs, RoundTripMode, RoundTripResult, RoundTrips, IPC_WARMUP_ROUND_TRIPS,
    PONG_IDLE_TIMEOUT, PONG_KNOBS_ENV, PONG_SUBCOMMAND,
};
pub use load::{spawn_cpu_load, LoadGuard};
pub use report::{
    beside_label, render_table, BenchRatios, BenchReport, IpcRoundTrips, LockstepBench,
};
