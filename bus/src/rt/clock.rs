//! CLOCK_MONOTONIC time and absolute-deadline sleeps; the [`Clock`] trait
//! that makes time injectable ([`MockClock`] in tests).

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

/// Current CLOCK_MONOTONIC time [ns]. Real-time safe (vDSO, no syscall).
#[inline]
pub fn now_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: valid pointer to a timespec; CLOCK_MONOTONIC always exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// Sleeps until CLOCK_MONOTONIC reaches `deadline_ns` (absolute, TIMER_ABSTIME).
/// Returns at once if the deadline has passed. Retries on EINTR, so a signal
/// (e.g. our SIGINT handler) never cuts the sleep short: the caller checks
/// [`crate::shutdown::requested`] once per cycle instead. Real-time safe.
pub fn sleep_until_ns(deadline_ns: u64) {
    let ts = libc::timespec {
        tv_sec: (deadline_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (deadline_ns % 1_000_000_000) as libc::c_long,
    };
    loop {
        // SAFETY: valid timespec; the remainder pointer may be null with TIMER_ABSTIME.
        let rc = unsafe {
            libc::clock_nanosleep(
                libc::CLOCK_MONOTONIC,
                libc::TIMER_ABSTIME,
                &ts,
                std::ptr::null_mut(),
            )
        };
        // clock_nanosleep returns the error number directly (not via errno).
        if rc != libc::EINTR {
            return;
        }
    }
}

/// Sleeps until `deadline_ns − spin_ns`, then busy-spins until `deadline_ns`.
///
/// The spin tail trades CPU for wake-up precision: sleep-based wake-ups are
/// tens of µs late here, the spin cuts that to about 1 µs. With `spin_ns == 0`
/// this is [`sleep_until_ns`]. Real-time safe.
pub fn sleep_until_spin_ns(deadline_ns: u64, spin_ns: u64) {
    if spin_ns == 0 {
        sleep_until_ns(deadline_ns);
        return;
    }
    let sleep_to = deadline_ns.saturating_sub(spin_ns);
    if now_ns() < sleep_to {
        sleep_until_ns(sleep_to);
    }
    while now_ns() < deadline_ns {
        std::hint::spin_loop();
    }
}

/// A source of monotonic time that can also sleep until an absolute time.
pub trait Clock {
    /// Current time [ns].
    fn now_ns(&self) -> u64;
    /// Sleep until `deadline_ns`; the last `spin_ns` may be busy-waited.
    /// Must return at once if the deadline has passed.
    fn sleep_until_ns(&self, deadline_ns: u64, spin_ns: u64);
}

/// The real CLOCK_MONOTONIC.
#[derive(Debug, Clone, Copy, Default)]
pub struct MonotonicClock;

impl Clock for MonotonicClock {
    #[inline]
    fn now_ns(&self) -> u64 {
        now_ns()
    }
    #[inline]
    fn sleep_until_ns(&self, deadline_ns: u64, spin_ns: u64) {
        sleep_until_spin_ns(deadline_ns, spin_ns)
    }
}

#[derive(Debug, Default)]
struct MockState {
    now_ns: AtomicU64,
    sleeps: AtomicU64,
}

/// A clock that only moves when told to. Clones share the same time, so a
/// test keeps one clone and hands the other to the code under test.
///
/// `sleep_until_ns` jumps the time to the deadline (if in the future) and
/// counts the sleep; simulated work is `advance_ns`.
#[derive(Debug, Clone, Default)]
pub struct MockClock(Arc<MockState>);

impl MockClock {
    pub fn new(start_ns: u64) -> Self {
        let c = Self::default();
        c.set_ns(start_ns);
        c
    }
    pub fn set_ns(&self, t_ns: u64) {
        self.0.now_ns.store(t_ns, Ordering::Relaxed);
    }
    pub fn advance_ns(&self, d_ns: u64) {
        self.0.now_ns.fetch_add(d_ns, Ordering::Relaxed);
    }
    /// Number of sleeps that actually had to wait (deadline in the future).
    pub fn sleeps(&self) -> u64 {
        self.0.sleeps.load(Ordering::Relaxed)
    }
}

impl Clock for MockClock {
    fn now_ns(&self) -> u64 {
        self.0.now_ns.load(Ordering::Relaxed)
    }
    fn sleep_until_ns(&self, deadline_ns: u64, _spin_ns: u64) {
        if deadline_ns > self.now_ns() {
            self.0.sleeps.fetch_add(1, Ordering::Relaxed);
            self.set_ns(deadline_ns);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn monotonic_clock_moves_forward_and_sleep_reaches_deadline() {
        let a = now_ns();
        let deadline = a + 200_000;
        sleep_until_ns(deadline);
        assert!(now_ns() >= deadline);
        // spin variant reaches the deadline too (no upper-bound assertion: flaky here)
        let d2 = now_ns() + 300_000;
        sleep_until_spin_ns(d2, 100_000);
        assert!(now_ns() >= d2);
        // a deadline in the past returns at once, without error
        sleep_until_ns(1);
    }
}
