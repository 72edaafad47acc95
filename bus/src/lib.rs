//! hil-bus: the transport — iceoryx2 service settings, the realtime and
//! lockstep runners, the periodic-loop / timing helpers. What the tasks
//! agree on without a transport (messages, signal schema, schedule, links)
//! is `hil-core`.
//!
//! Knows nothing of driveline equations.
//!
//! Modules:
//! - [`services`]: per-rig-instance iceoryx2 config (namespace prefix), the
//!   service names and their fixed settings (one builder per kind, so every
//!   process opens them identically), the lockstep event services, stale
//!   resource clean-up, and the [`services::Bus`] helper (node + ports).
//! - [`connect`]: `connect.json`, what an outside process needs to attach
//!   ([`connect::ConnectInfo`], written by the rig, read by the C client).
//! - [`namespace`]: one rig instance's namespace: ids, prefixes, the
//!   per-user runtime directory, the iceoryx2 config, node listing and
//!   stale clean-up (re-exported by [`services`]).
//! - [`error`]: [`error::ProcessError`], why a loop process could not run.
//! - [`files`]: atomic writes of the run's result files; errors name the file.
//! - [`shutdown`]: SIGINT/SIGTERM → an atomic flag the loops poll.
//! - [`rt`]: CLOCK_MONOTONIC time, absolute-deadline sleeps with an optional
//!   spin tail, the [`rt::PeriodicTimer`] (with an injectable [`rt::Clock`]),
//!   and the real-time knobs (SCHED_FIFO, affinity, mlockall, timer slack) that
//!   degrade to warnings instead of failing.
//! - [`timing`]: preallocated HDR-histogram loop statistics, deadline-miss
//!   bookkeeping, the overrun policy, and the `TimingReport` / summary.json shapes.
//! - [`runner`]: the realtime and lockstep transports and loops driving a
//!   process's `hil_core::system::System` over iceoryx2
//!   ([`runner::Endpoints`]: its publishers and subscribers, from the topology).
//!
//! Real-time-path rule for everything here: functions documented as
//! "real-time safe" neither allocate, lock, nor log.

pub mod config;
pub mod connect;
pub mod error;
pub mod files;
pub mod namespace;
pub mod process;
pub mod rt;
pub mod runner;
pub mod services;
pub mod shutdown;
pub mod timing;

// The unit-test binary counts its own allocations so tests can assert that the
// real-time-path functions allocate nothing.
#[cfg(test)]
#[global_allocator]
static TEST_ALLOCATOR: hil_core::alloc_count::CountingAllocator =
    hil_core::alloc_count::CountingAllocator;
