//! hil-bus: what the clutch-hil processes share — message payloads, iceoryx2
//! service settings, and the periodic-loop / timing helpers.
//!
//! Knows nothing of driveline equations.
//!
//! Modules:
//! - [`msg`]: the `#[repr(C)]` payloads and their [`msg::Validate`] checks
//!   (wrong session, NaN/Inf, out-of-range values are rejected, never integrated).
//! - [`services`]: per-rig-instance iceoryx2 config (namespace prefix), the
//!   service names and their fixed settings (one builder per kind, so every
//!   process opens them identically), the lockstep event services, stale
//!   resource clean-up, and the [`services::Bus`] helper (node + ports).
//! - [`error`]: [`error::FieldError`], the typed "key: reason" of every validation.
//! - [`files`]: atomic writes of the run's result files; errors name the file.
//! - [`shutdown`]: SIGINT/SIGTERM → an atomic flag the loops poll.
//! - [`rt`]: CLOCK_MONOTONIC time, absolute-deadline sleeps with an optional
//!   spin tail, the [`rt::PeriodicTimer`] (with an injectable [`rt::Clock`]),
//!   and the real-time knobs (SCHED_FIFO, affinity, mlockall, timer slack) that
//!   degrade to warnings instead of failing.
//! - [`timing`]: preallocated HDR-histogram loop statistics, deadline-miss
//!   bookkeeping, the overrun policy, and the `TimingReport` / summary.json shapes.
//! - [`alloc_count`]: a counting global allocator to prove the steady-state
//!   loops allocate nothing.
//! - [`schedule`]: the tick schedule written once — the [`schedule::Task`]
//!   trait, each task's typed inputs, the visibility rule of every link.
//! - [`runner`]: the realtime and lockstep runners driving any task over
//!   iceoryx2 ([`runner::Ports`] per process).
//! - [`signals`]: the signal schema — per message, entities, names, units and
//!   accessors; the trace writer, CSV, `.rrd` read-back and plots read it.
//! - [`link`]: deterministic per-link fault injection (delay, jitter, drops,
//!   stuck value, offset, noise) in ticks, allocation-free after construction.
//!
//! Real-time-path rule for everything here: functions documented as
//! "real-time safe" neither allocate, lock, nor log.

pub mod alloc_count;
pub mod config;
pub mod error;
pub mod files;
pub mod link;
pub mod msg;
pub mod process;
pub mod rt;
pub mod runner;
pub mod schedule;
pub mod services;
pub mod shutdown;
pub mod signals;
pub mod timing;

// The unit-test binary counts its own allocations so tests can assert that the
// real-time-path functions allocate nothing.
#[cfg(test)]
#[global_allocator]
static TEST_ALLOCATOR: alloc_count::CountingAllocator = alloc_count::CountingAllocator;
