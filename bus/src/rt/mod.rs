//! Real-time loop helpers, in three parts:
//!
//! - [`clock`]: CLOCK_MONOTONIC time, absolute-deadline sleeps (with an
//!   optional spin tail), the injectable [`Clock`] ([`MonotonicClock`] for
//!   real loops, [`MockClock`] for tests).
//! - [`timer`]: the absolute-deadline [`PeriodicTimer`] (miss and skip
//!   policy), [`CycleTiming`] and the preallocated [`WakeLog`].
//! - [`knobs`]: the OS real-time settings ([`RtKnobs`]: SCHED_FIFO, affinity,
//!   mlockall, timer slack, spin tail) that degrade to warnings instead of
//!   failing, what was obtained ([`RtObtained`]), and the PM QoS request
//!   ([`request_cpu_dma_latency`]).
//!
//! Why absolute deadlines: a loop of relative `sleep(1 ms)` drifts (it runs at
//! roughly 940 Hz on this kind of machine, since every sleep adds wake-up
//! latency). Deadline `k` is always `start + k·period`, so lateness never
//! accumulates, and every process started with the same `start` is
//! phase-aligned to the others.
//!
//! Timing assertions against the real clock are flaky on a shared 2-core VM,
//! so the timer logic is tested with [`MockClock`].

pub mod clock;
pub mod knobs;
pub mod timer;

pub use clock::{now_ns, sleep_until_ns, sleep_until_spin_ns, Clock, MockClock, MonotonicClock};
pub use knobs::{
    apply, apply_to_process, current_cpus, request_cpu_dma_latency, CpuDmaLatency,
    CpuDmaLatencyError, RtKnobs, RtObtained,
};
pub use timer::{CycleTiming, PeriodicTimer, WakeLog, WAKE_LOG_CAPACITY};
