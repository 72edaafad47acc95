//! hil-core: what every clutch-hil task agrees on, with no transport in it —
//! model crates and the ECU library build against this crate only; the
//! iceoryx2 transport (services, runners, RT knobs) is `hil-bus`.
//!
//! Modules:
//! - [`msg`]: the `#[repr(C)]` payloads (the bus ABI).
//! - [`validate`]: their [`msg::Validate`] checks (wrong session, NaN/Inf,
//!   out-of-range values are rejected, never integrated).
//! - [`signals`]: the signal schema — per message, entities, names, units and
//!   accessors; the trace writer, CSV, `.rrd` read-back and plots read it.
//! - [`schedule`]: the [`schedule::Task`] trait, each task's typed inputs,
//!   the visibility rule of every link.
//! - [`topology`]: the tasks, topics and links of the system, their lags
//!   and fault sections; the tick order compiled from the zero-lag links.
//! - [`tasks`]: one row per task ([`tasks::TASKS`]): name, binary, rate,
//!   lockstep role, realtime phase and priority, external role.
//! - [`system`]: the tasks of one process and their inbound links, stepped
//!   by one `step_tick` over a [`system::Transport`] (in-process, lockstep,
//!   realtime are transports).
//! - [`link`]: deterministic per-link fault injection (delay, jitter, drops,
//!   stuck value, offset, noise) in ticks, allocation-free after construction.
//! - [`run_file`]: `run.json` typed once ([`run_file::RunFile`], generic over
//!   the sections each reader needs) and the ECU period in plant ticks
//!   ([`run_file::ecu_period_ticks`], its one computation).
//! - [`run_mode`]: [`run_mode::RunMode`], the one run-mode type and parser.
//! - [`error`]: [`error::FieldError`], the typed "key: reason" of every validation.
//! - [`alloc_count`]: a counting global allocator to prove the steady-state
//!   loops allocate nothing.
//!
//! Real-time-path rule for everything here: functions documented as
//! "real-time safe" neither allocate, lock, nor log.

pub mod alloc_count;
pub mod error;
pub mod link;
pub mod msg;
pub mod per_topic;
pub mod run_file;
pub mod run_mode;
pub mod schedule;
pub mod signals;
pub mod system;
pub mod tasks;
pub mod topology;
pub mod validate;

// The unit-test binary counts its own allocations so tests can assert that the
// real-time-path functions allocate nothing.
#[cfg(test)]
#[global_allocator]
static TEST_ALLOCATOR: alloc_count::CountingAllocator = alloc_count::CountingAllocator;
