//! The absolute-deadline [`PeriodicTimer`]: deadline `k` is
//! `start + k·period + phase`; a cycle that ends after deadline `k+1` is a
//! miss and the overdue releases are skipped, never run in a burst.

use serde::{Deserialize, Serialize};

use super::clock::{Clock, MonotonicClock};

/// Timing of one executed cycle, produced by [`PeriodicTimer::end_cycle`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct CycleTiming {
    /// Cycle index `k` (deadline `start + k·period`). With phase alignment this
    /// is also the tick of the cycle.
    pub cycle: u64,
    /// Deadline (release time) of the cycle [ns].
    pub deadline_ns: u64,
    /// When the loop woke for it [ns].
    pub wake_ns: u64,
    /// When its work ended [ns].
    pub end_ns: u64,
    /// Deadlines missed by this cycle: the number of later cycles whose
    /// release passed before the work ended (0 on time; ≥ 1 iff the work ended
    /// after deadline `k+1`). Those cycles are skipped, not run late.
    pub missed_deadlines: u64,
}

impl CycleTiming {
    /// Wake-up lateness, `wake − deadline` (as cyclictest) [ns].
    #[inline]
    pub fn lateness_ns(&self) -> u64 {
        self.wake_ns.saturating_sub(self.deadline_ns)
    }
    /// Execution time, `end − wake` [ns].
    #[inline]
    pub fn exec_ns(&self) -> u64 {
        self.end_ns.saturating_sub(self.wake_ns)
    }
    #[inline]
    pub fn missed(&self) -> bool {
        self.missed_deadlines > 0
    }
}

/// Absolute-deadline periodic timer: deadline `k` is `start + k·period`.
///
/// Loop shape (all calls real-time safe):
/// ```ignore
/// let mut timer = PeriodicTimer::new(start_mono_ns, 1_000_000);
/// loop {
///     let lateness_ns = timer.wait_next();
///     /* work for cycle timer.cycle() */
///     let t = timer.end_cycle();
///     if let OverrunAction::Halt { .. } = stats.on_cycle_end(&t) { break; }
/// }
/// ```
///
/// **Miss and skip policy.** Cycle `k` misses when its work ends after
/// deadline `k+1` (the release of the next cycle). The timer then does *not*
/// run the overdue cycles back-to-back to catch up (a burst would hand the
/// downstream processes several samples at once and make the next cycles late
/// too); it continues at the first deadline not yet passed, and every release
/// skipped that way counts as one missed deadline
/// ([`CycleTiming::missed_deadlines`]). So a cycle of 1.5 periods costs 1
/// miss, one of 3.2 periods costs 3, and a cycle index never runs twice or out
/// of order. A process whose code needs "one step per tick" (the plant) sees
/// the jump in [`PeriodicTimer::cycle`] and can integrate the skipped ticks
/// in its next cycle.
///
/// A late *wake* (the OS let us sleep past the deadline) is not a skip: the
/// cycle runs, its lateness is reported, and if that pushes its end past the
/// next deadline it counts as a miss by the rule above.
///
/// If `start` is already in the past at the first `wait_next`, the loop joins
/// at the first deadline not yet passed; cycles before it are counted in
/// [`PeriodicTimer::startup_skipped`], not as misses (they were never this
/// process's to run).
#[derive(Debug)]
pub struct PeriodicTimer<C: Clock = MonotonicClock> {
    clock: C,
    start_ns: u64,
    period_ns: u64,
    /// Offset of every deadline after `start + k·period` [ns], `< period`.
    phase_ns: u64,
    spin_ns: u64,
    /// Cycle the next `wait_next` sleeps for; `None` before the first call.
    next_cycle: Option<u64>,
    /// The cycle currently running (between `wait_next` and `end_cycle`).
    current: Option<(u64, u64)>, // (cycle, wake_ns)
    last: Option<CycleTiming>,
    startup_skipped: u64,
}

impl PeriodicTimer<MonotonicClock> {
    /// Timer on CLOCK_MONOTONIC with deadlines `start_ns + k·period_ns`.
    pub fn new(start_ns: u64, period_ns: u64) -> Self {
        Self::with_clock(MonotonicClock, start_ns, period_ns)
    }
}

impl<C: Clock> PeriodicTimer<C> {
    /// Timer on any [`Clock`]. Panics if `period_ns == 0` (a programming error:
    /// periods come from validated constants).
    pub fn with_clock(clock: C, start_ns: u64, period_ns: u64) -> Self {
        assert!(period_ns > 0, "PeriodicTimer: period must be > 0");
        Self {
            clock,
            start_ns,
            period_ns,
            phase_ns: 0,
            spin_ns: 0,
            next_cycle: None,
            current: None,
            last: None,
            startup_skipped: 0,
        }
    }

    /// Busy-spin the last `spin_ns` before each deadline (0 = pure sleep).
    /// Clamped to one period.
    pub fn set_spin_ns(&mut self, spin_ns: u64) {
        self.spin_ns = spin_ns.min(self.period_ns);
    }

    /// Phase offset: deadline `k` becomes `start + k·period + phase` [ns],
    /// so loops sharing one start time can run one after the other within a
    /// period (the ECU just after the plant publishes, the actuator just after
    /// the ECU). Clamped below one period. Set it before the first
    /// [`wait_next`](Self::wait_next).
    pub fn set_phase_ns(&mut self, phase_ns: u64) {
        self.phase_ns = phase_ns.min(self.period_ns - 1);
    }

    pub fn phase_ns(&self) -> u64 {
        self.phase_ns
    }

    pub fn clock(&self) -> &C {
        &self.clock
    }
    pub fn start_ns(&self) -> u64 {
        self.start_ns
    }
    pub fn period_ns(&self) -> u64 {
        self.period_ns
    }
    /// Deadline (release time) of cycle `k`: `start + k·period + phase` [ns].
    #[inline]
    pub fn deadline_ns(&self, k: u64) -> u64 {
        self.origin_ns()
            .saturating_add(k.saturating_mul(self.period_ns))
    }

    /// Deadline of cycle 0 [ns].
    #[inline]
    fn origin_ns(&self) -> u64 {
        self.start_ns.saturating_add(self.phase_ns)
    }
    /// Index of the cycle currently running (the one the last `wait_next`
    /// woke for); 0 before the first `wait_next`.
    #[inline]
    pub fn cycle(&self) -> u64 {
        self.current
            .map(|(k, _)| k)
            .or(self.last.map(|t| t.cycle))
            .unwrap_or(0)
    }
    /// The last cycle closed by [`end_cycle`](Self::end_cycle) (explicitly or
    /// implicitly by `wait_next`).
    pub fn last_cycle(&self) -> Option<CycleTiming> {
        self.last
    }
    /// Cycles before the first one this loop ran because it started after `start`.
    pub fn startup_skipped(&self) -> u64 {
        self.startup_skipped
    }

    /// First cycle index whose deadline is `>= t_ns`.
    #[inline]
    fn first_cycle_not_before(&self, t_ns: u64) -> u64 {
        let origin = self.origin_ns();
        if t_ns <= origin {
            0
        } else {
            (t_ns - origin).div_ceil(self.period_ns)
        }
    }

    /// Closes the running cycle: reads the clock as its end, decides how many
    /// deadlines it missed, and plans the next cycle (skipping the overdue
    /// ones, see the type docs). Returns `None` if no cycle is running.
    /// Real-time safe.
    pub fn end_cycle(&mut self) -> Option<CycleTiming> {
        let (k, wake_ns) = self.current.take()?;
        let end_ns = self.clock.now_ns();
        // The next cycle is the first one whose deadline has not passed yet at
        // the end of this one, but never earlier than k + 1. An end exactly at
        // deadline k+1 is on time ("after" is strict).
        let next = self.first_cycle_not_before(end_ns).max(k + 1);
        let timing = CycleTiming {
            cycle: k,
            deadline_ns: self.deadline_ns(k),
            wake_ns,
            end_ns,
            missed_deadlines: next - (k + 1),
        };
        self.next_cycle = Some(next);
        self.last = Some(timing);
        Some(timing)
    }

    /// Sleeps until the deadline of the next cycle and returns the wake
    /// lateness (`now − deadline`, ≥ 0) [ns]. Does not sleep when that
    /// deadline has already passed. If the previous cycle was not closed with
    /// [`end_cycle`](Self::end_cycle), it is closed here (its end = now).
    /// Real-time safe.
    pub fn wait_next(&mut self) -> u64 {
        if self.current.is_some() {
            self.end_cycle();
        }
        let k = match self.next_cycle {
            Some(k) => k,
            None => {
                let k = self.first_cycle_not_before(self.clock.now_ns());
                self.startup_skipped = k;
                k
            }
        };
        let deadline = self.deadline_ns(k);
        if self.clock.now_ns() < deadline {
            self.clock.sleep_until_ns(deadline, self.spin_ns);
        }
        let wake_ns = self.clock.now_ns();
        self.current = Some((k, wake_ns));
        self.next_cycle = Some(k + 1);
        wake_ns.saturating_sub(deadline)
    }
}

/// Per-cycle record of a loop's wake-up lateness and misses, for the
/// timeline figure of `rig bench` (`[timing] wake_log = true`).
///
/// Preallocated: [`WakeLog::with_capacity`] reserves every entry up front and
/// [`WakeLog::record`] never grows it (entries past the capacity are counted
/// in [`WakeLog::dropped`], not stored), so recording is real-time safe.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct WakeLog {
    /// Cycle index of each entry.
    pub cycle: Vec<u64>,
    /// Wake-up lateness of each entry [µs].
    pub wake_late_us: Vec<f32>,
    /// Deadlines that cycle missed (0 = on time).
    pub missed: Vec<u32>,
    /// Cycles not stored because the log was full.
    pub dropped: u64,
}

/// Entries a process reserves for its wake log: 65 s at 1 kHz (≈ 1 MB).
pub const WAKE_LOG_CAPACITY: usize = 65_536;

impl WakeLog {
    /// A log holding up to `n` cycles (allocates now, never later).
    pub fn with_capacity(n: usize) -> Self {
        WakeLog {
            cycle: Vec::with_capacity(n),
            wake_late_us: Vec::with_capacity(n),
            missed: Vec::with_capacity(n),
            dropped: 0,
        }
    }

    /// Records one executed cycle. Real-time safe (no allocation).
    #[inline]
    pub fn record(&mut self, t: &CycleTiming) {
        if self.cycle.len() < self.cycle.capacity() {
            self.cycle.push(t.cycle);
            self.wake_late_us.push(t.lateness_ns() as f32 / 1000.0);
            self.missed
                .push(t.missed_deadlines.min(u32::MAX as u64) as u32);
        } else if self.cycle.capacity() > 0 {
            self.dropped += 1;
        }
    }

    pub fn len(&self) -> usize {
        self.cycle.len()
    }

    pub fn is_empty(&self) -> bool {
        self.cycle.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rt::clock::MockClock;
    use hil_core::alloc_count::thread_allocations;

    const P: u64 = 1_000_000; // 1 ms

    fn timer_at(start: u64, now: u64) -> (MockClock, PeriodicTimer<MockClock>) {
        let clock = MockClock::new(now);
        let timer = PeriodicTimer::with_clock(clock.clone(), start, P);
        (clock, timer)
    }

    #[test]
    fn deadlines_are_absolute_not_relative() {
        let (clock, mut t) = timer_at(10 * P, 0);
        for k in 0..5u64 {
            let late = t.wait_next();
            assert_eq!(late, 0);
            assert_eq!(t.cycle(), k);
            assert_eq!(clock.now_ns(), 10 * P + k * P);
            // variable work that stays within the period must not shift later deadlines
            clock.advance_ns(100_000 * (k + 1));
            let ct = t.end_cycle().unwrap();
            assert_eq!(ct.missed_deadlines, 0);
            assert_eq!(ct.exec_ns(), 100_000 * (k + 1));
        }
    }

    #[test]
    fn late_wake_reports_lateness_and_does_not_sleep() {
        let (clock, mut t) = timer_at(0, 0);
        t.wait_next(); // cycle 0 at t=0
        t.end_cycle();
        // something after end_cycle (e.g. publishing a report) runs past deadline 1
        clock.advance_ns(P + 50_000);
        let sleeps_before = clock.sleeps();
        let late = t.wait_next();
        assert_eq!(t.cycle(), 1, "a late wake is not a skip");
        assert_eq!(late, 50_000);
        assert_eq!(
            clock.sleeps(),
            sleeps_before,
            "deadline passed: must not sleep"
        );
    }

    #[test]
    fn overrun_skips_to_next_future_deadline_and_counts_each_skipped_release() {
        let (clock, mut t) = timer_at(0, 0);
        t.wait_next();
        clock.advance_ns(P / 2);
        assert_eq!(t.end_cycle().unwrap().missed_deadlines, 0);

        // cycle 1: work of 1.5 periods ends after deadline 2 → 1 miss, cycle 2 skipped
        t.wait_next();
        assert_eq!(t.cycle(), 1);
        clock.advance_ns(3 * P / 2);
        let ct = t.end_cycle().unwrap();
        assert_eq!(ct.cycle, 1);
        assert_eq!(ct.missed_deadlines, 1);
        let late = t.wait_next();
        assert_eq!(t.cycle(), 3, "no catch-up burst: cycle 2 is skipped");
        assert_eq!(late, 0);
        assert_eq!(clock.now_ns(), 3 * P);

        // cycle 3: work of 3.2 periods → deadlines 4, 5, 6 passed → 3 misses, next is 7
        clock.advance_ns(3 * P + P / 5);
        let ct = t.end_cycle().unwrap();
        assert_eq!(ct.missed_deadlines, 3);
        t.wait_next();
        assert_eq!(t.cycle(), 7);
        assert_eq!(clock.now_ns(), 7 * P);
    }

    #[test]
    fn ending_exactly_at_next_deadline_is_not_a_miss() {
        let (clock, mut t) = timer_at(0, 0);
        t.wait_next();
        clock.advance_ns(P);
        let ct = t.end_cycle().unwrap();
        assert_eq!(ct.missed_deadlines, 0);
        t.wait_next();
        assert_eq!(t.cycle(), 1);
        // one ns later is a miss
        clock.advance_ns(P + 1);
        assert_eq!(t.end_cycle().unwrap().missed_deadlines, 1);
    }

    #[test]
    fn implicit_end_cycle_in_wait_next_applies_the_same_rule() {
        let (clock, mut t) = timer_at(0, 0);
        t.wait_next();
        clock.advance_ns(2 * P + 10); // past deadlines 1 and 2
        t.wait_next();
        assert_eq!(t.last_cycle().unwrap().missed_deadlines, 2);
        assert_eq!(t.cycle(), 3);
    }

    #[test]
    fn late_start_joins_at_first_future_deadline_without_misses() {
        let (clock, mut t) = timer_at(0, 5 * P + 1);
        t.wait_next();
        assert_eq!(t.cycle(), 6);
        assert_eq!(t.startup_skipped(), 6);
        assert_eq!(clock.now_ns(), 6 * P);
        clock.advance_ns(10);
        assert_eq!(t.end_cycle().unwrap().missed_deadlines, 0);
    }

    #[test]
    fn start_in_the_future_sleeps_until_start() {
        let (clock, mut t) = timer_at(3 * P, 0);
        assert_eq!(t.wait_next(), 0);
        assert_eq!(t.cycle(), 0);
        assert_eq!(clock.now_ns(), 3 * P);
        assert_eq!(t.startup_skipped(), 0);
    }

    #[test]
    fn end_cycle_without_running_cycle_is_none() {
        let (_clock, mut t) = timer_at(0, 0);
        assert!(t.end_cycle().is_none());
        t.wait_next();
        assert!(t.end_cycle().is_some());
        assert!(t.end_cycle().is_none());
    }

    #[test]
    fn wait_next_and_end_cycle_do_not_allocate() {
        let (clock, mut t) = timer_at(0, 0);
        t.wait_next();
        t.end_cycle();
        let before = thread_allocations();
        for i in 0..1000u64 {
            t.wait_next();
            clock.advance_ns(if i % 100 == 0 { 2 * P } else { P / 3 });
            std::hint::black_box(t.end_cycle());
        }
        assert_eq!(thread_allocations(), before);
    }

    #[test]
    fn phase_shifts_every_deadline_by_the_offset() {
        let (clock, mut t) = timer_at(10 * P, 0);
        t.set_phase_ns(300_000);
        for k in 0..4u64 {
            assert_eq!(t.wait_next(), 0);
            assert_eq!(t.cycle(), k);
            assert_eq!(
                clock.now_ns(),
                10 * P + k * P + 300_000,
                "deadline k = start + k·period + phase"
            );
            assert_eq!(t.deadline_ns(k), 10 * P + k * P + 300_000);
            clock.advance_ns(50_000);
            assert_eq!(t.end_cycle().unwrap().missed_deadlines, 0);
        }
        // the miss rule is relative to the shifted deadlines: ending 1 ns
        // after deadline k+1 (= start + (k+1)·P + phase) is a miss
        t.wait_next();
        let k = t.cycle();
        clock.set_ns(t.deadline_ns(k + 1));
        assert_eq!(t.end_cycle().unwrap().missed_deadlines, 0);
        t.wait_next();
        let k = t.cycle();
        clock.set_ns(t.deadline_ns(k + 1) + 1);
        assert_eq!(t.end_cycle().unwrap().missed_deadlines, 1);
    }

    #[test]
    fn phase_orders_loops_that_share_one_start() {
        // plant at phase 0, ECU at 300 µs, actuator at 600 µs: within every
        // tick they are released in that order, one after the other.
        let clock = MockClock::new(0);
        let mut timers: Vec<PeriodicTimer<MockClock>> = [0u64, 300_000, 600_000]
            .iter()
            .map(|&ph| {
                let mut t = PeriodicTimer::with_clock(clock.clone(), 5 * P, P);
                t.set_phase_ns(ph);
                t
            })
            .collect();
        for k in 0..3 {
            let d: Vec<u64> = timers.iter().map(|t| t.deadline_ns(k)).collect();
            assert!(
                d[0] < d[1] && d[1] < d[2] && d[2] < timers[0].deadline_ns(k + 1),
                "{d:?}"
            );
        }
        // a timer started late joins at the first shifted deadline not yet passed
        clock.set_ns(5 * P + 2 * P + 400_000);
        timers[2].wait_next();
        assert_eq!(
            timers[2].cycle(),
            2,
            "deadline 2 of the 600 µs loop is still ahead"
        );
        assert_eq!(clock.now_ns(), 5 * P + 2 * P + 600_000);
        timers[1].wait_next();
        assert_eq!(
            timers[1].cycle(),
            3,
            "deadline 2 of the 300 µs loop has passed"
        );
        // the phase is clamped below one period
        timers[0].set_phase_ns(5 * P);
        assert_eq!(timers[0].phase_ns(), P - 1);
    }

    #[test]
    fn wake_log_is_preallocated_and_never_grows() {
        let (clock, mut t) = timer_at(0, 0);
        let mut log = WakeLog::with_capacity(100);
        let before = thread_allocations();
        for i in 0..150u64 {
            t.wait_next();
            clock.advance_ns(if i == 10 { 2 * P + 1000 } else { 1000 });
            log.record(&t.end_cycle().unwrap());
        }
        assert_eq!(thread_allocations(), before);
        assert_eq!(log.len(), 100);
        assert_eq!(log.dropped, 50);
        assert_eq!(log.missed[10], 2);
        assert_eq!(
            log.cycle[11], 13,
            "the two skipped releases are not logged as cycles"
        );
        assert!(WakeLog::default().is_empty());
    }
}
