//! Real-time loop helpers: CLOCK_MONOTONIC time, absolute-deadline sleeps,
//! the [`PeriodicTimer`], and the OS real-time knobs.
//!
//! Why absolute deadlines: a loop of relative `sleep(1 ms)` drifts (it runs at
//! roughly 940 Hz on this kind of machine, since every sleep adds wake-up
//! latency). Deadline `k` is always `start + k·period`, so lateness never
//! accumulates, and every process started with the same `start` is
//! phase-aligned to the others.
//!
//! Time is injectable through [`Clock`]: [`MonotonicClock`] for real loops,
//! [`MockClock`] for tests (timing assertions against the real clock are
//! flaky on a shared 2-core VM; logic is tested with the mock instead).

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

use serde::{Deserialize, Serialize};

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

/// Requested OS real-time settings, from the scenario's timing section or flags.
/// Every field is optional; the default asks for nothing special.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RtKnobs {
    /// SCHED_FIFO priority (1..=99) for the calling thread.
    pub rt_priority: Option<i32>,
    /// CPU affinity of the calling thread (CPU indices).
    pub cpus: Option<Vec<usize>>,
    /// Lock all current and future pages (`mlockall(MCL_CURRENT|MCL_FUTURE)`),
    /// and pre-fault some stack. Call [`apply`] after creating the iceoryx2
    /// ports, so their shared memory is locked too.
    pub mlockall: bool,
    /// Timer slack of the calling thread [ns] (default is 50 µs for normal
    /// threads; 1 is the smallest, 0 would mean "reset to default").
    pub timer_slack_ns: Option<u64>,
    /// Busy-spin tail before each deadline [µs] (0 = sleep only).
    pub spin_us: u64,
}

impl RtKnobs {
    /// The spin tail in ns, for [`PeriodicTimer::set_spin_ns`].
    pub fn spin_ns(&self) -> u64 {
        self.spin_us.saturating_mul(1000)
    }

    /// Checks the values before anything is applied; the error names the field.
    pub fn validate(&self) -> Result<(), String> {
        if let Some(p) = self.rt_priority {
            if !(1..=99).contains(&p) {
                return Err(format!("rt_priority: must be in 1..=99, got {p}"));
            }
        }
        if let Some(cpus) = &self.cpus {
            if cpus.is_empty() {
                return Err("cpus: must list at least one CPU".into());
            }
            if let Some(c) = cpus.iter().find(|&&c| c >= libc::CPU_SETSIZE as usize) {
                return Err(format!(
                    "cpus: CPU index {c} is out of range (< {})",
                    libc::CPU_SETSIZE
                ));
            }
        }
        if let Some(s) = self.timer_slack_ns {
            if s == 0 || s > 1_000_000_000 {
                return Err(format!(
                    "timer_slack_ns: must be in 1..=1000000000, got {s}"
                ));
            }
        }
        if self.spin_us > 100_000 {
            return Err(format!(
                "spin_us: must be at most 100000 (0.1 s), got {}",
                self.spin_us
            ));
        }
        Ok(())
    }
}

/// What the OS actually gave, to go next to the request in summary.json.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct RtObtained {
    /// Scheduling policy of the calling thread after `apply` ("SCHED_FIFO", "SCHED_OTHER", ...).
    pub sched_policy: String,
    /// Real-time priority obtained (None unless SCHED_FIFO/SCHED_RR).
    pub rt_priority: Option<i32>,
    /// CPUs the calling thread may run on after `apply`.
    pub cpus: Vec<usize>,
    /// Whether mlockall succeeded (false if not requested).
    pub mlockall: bool,
    /// Timer slack of the calling thread after `apply` [ns].
    pub timer_slack_ns: u64,
    /// Spin tail in use [µs] (always as requested; needs no permission).
    pub spin_us: u64,
    /// One line per refused or adjusted request.
    pub warnings: Vec<String>,
}

fn os_error() -> String {
    std::io::Error::last_os_error().to_string()
}

fn current_policy() -> (String, Option<i32>) {
    // SAFETY: plain syscalls on the calling thread (pid 0).
    let policy = unsafe { libc::sched_getscheduler(0) };
    let mut param = libc::sched_param { sched_priority: 0 };
    unsafe { libc::sched_getparam(0, &mut param) };
    let prio = matches!(policy, libc::SCHED_FIFO | libc::SCHED_RR).then_some(param.sched_priority);
    (policy_name(policy).to_string(), prio)
}

fn policy_name(policy: i32) -> &'static str {
    match policy {
        libc::SCHED_OTHER => "SCHED_OTHER",
        libc::SCHED_FIFO => "SCHED_FIFO",
        libc::SCHED_RR => "SCHED_RR",
        libc::SCHED_BATCH => "SCHED_BATCH",
        libc::SCHED_IDLE => "SCHED_IDLE",
        _ => "unknown",
    }
}

fn current_cpus() -> Vec<usize> {
    // SAFETY: cpu_set_t is plain data; zeroed is a valid empty set.
    let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
    let rc =
        unsafe { libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set) };
    if rc != 0 {
        return Vec::new();
    }
    (0..libc::CPU_SETSIZE as usize)
        .filter(|&c| unsafe { libc::CPU_ISSET(c, &set) })
        .collect()
}

fn current_timer_slack_ns() -> u64 {
    // SAFETY: PR_GET_TIMERSLACK takes no pointer and returns the slack.
    let r = unsafe { libc::prctl(libc::PR_GET_TIMERSLACK, 0, 0, 0, 0) };
    r.max(0) as u64
}

/// Touch this much stack once after mlockall, so the first deep call in the
/// loop does not page-fault. Small enough for a 2 MiB thread stack.
const STACK_PREFAULT_BYTES: usize = 256 * 1024;

#[inline(never)]
fn prefault_stack() {
    let buf = [0u8; STACK_PREFAULT_BYTES];
    std::hint::black_box(&buf);
}

/// Applies the knobs to the calling thread (priority, affinity, timer slack)
/// and process (mlockall). Never fails: each refusal becomes one warning line
/// in [`RtObtained::warnings`] and the loop runs with what it got. Invalid
/// values (see [`RtKnobs::validate`]) are reported as warnings too, so call
/// `validate` up front to reject them as bad input instead.
///
/// Not real-time safe (syscalls, allocation): call once before the loop.
pub fn apply(knobs: &RtKnobs) -> RtObtained {
    let mut warnings = Vec::new();
    let mut mlocked = false;

    if let Some(cpus) = &knobs.cpus {
        let online = unsafe { libc::sysconf(libc::_SC_NPROCESSORS_CONF) }.max(1) as usize;
        // SAFETY: zeroed cpu_set_t is an empty set; CPU_SET only touches the set.
        let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
        let mut any = false;
        for &c in cpus {
            if c >= online || c >= libc::CPU_SETSIZE as usize {
                warnings.push(format!(
                    "cpus: CPU {c} does not exist (this machine has {online}); ignored"
                ));
            } else {
                unsafe { libc::CPU_SET(c, &mut set) };
                any = true;
            }
        }
        if any {
            let rc =
                unsafe { libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) };
            if rc != 0 {
                warnings.push(format!(
                    "cpus: sched_setaffinity({cpus:?}) refused: {}; running unpinned",
                    os_error()
                ));
            }
        } else {
            warnings.push("cpus: no usable CPU in the list; running unpinned".into());
        }
    }

    if knobs.mlockall {
        // SAFETY: plain syscall.
        let rc = unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) };
        if rc == 0 {
            mlocked = true;
            prefault_stack();
        } else {
            warnings.push(format!("mlockall: refused: {} (needs CAP_IPC_LOCK or a higher RLIMIT_MEMLOCK); pages may fault", os_error()));
        }
    }

    if let Some(slack) = knobs.timer_slack_ns {
        // 0 would reset to the default slack, not "no slack": use 1 instead.
        let slack = slack.max(1);
        let rc = unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, slack as libc::c_ulong, 0, 0, 0) };
        if rc != 0 {
            warnings.push(format!(
                "timer_slack_ns: prctl(PR_SET_TIMERSLACK, {slack}) refused: {}",
                os_error()
            ));
        }
    }

    // Priority last, so the set-up above still runs at normal priority.
    if let Some(prio) = knobs.rt_priority {
        let (lo, hi) = unsafe {
            (
                libc::sched_get_priority_min(libc::SCHED_FIFO),
                libc::sched_get_priority_max(libc::SCHED_FIFO),
            )
        };
        if prio < lo || prio > hi {
            warnings.push(format!(
                "rt_priority: {prio} is outside {lo}..={hi}; staying at normal priority"
            ));
        } else {
            let param = libc::sched_param {
                sched_priority: prio,
            };
            let rc = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
            if rc != 0 {
                warnings.push(format!(
                    "rt_priority: SCHED_FIFO {prio} refused: {} (needs root/CAP_SYS_NICE or RLIMIT_RTPRIO); staying at normal priority",
                    os_error()
                ));
            }
        }
    }

    let (sched_policy, rt_priority) = current_policy();
    if knobs.rt_priority.is_some() && rt_priority.is_some() && knobs.spin_us > 0 {
        warnings.push(format!(
            "spin_us: spinning {} µs per cycle at SCHED_FIFO can starve other processes on a 2-core machine",
            knobs.spin_us
        ));
    }
    RtObtained {
        sched_policy,
        rt_priority,
        cpus: current_cpus(),
        mlockall: mlocked,
        timer_slack_ns: current_timer_slack_ns(),
        spin_us: knobs.spin_us,
        warnings,
    }
}

/// A held PM QoS request on `/dev/cpu_dma_latency`: while it is open, no
/// CPU enters an idle state whose exit latency exceeds the value, which is
/// what `cyclictest` does by default (it writes 0). On this kind of VM the
/// guest idle driver (haltpoll) then polls instead of halting, and a timer
/// wake-up no longer pays the exit from halt (tens of µs, sometimes far
/// more). System-wide; released when dropped.
#[derive(Debug)]
pub struct CpuDmaLatency {
    _file: std::fs::File,
    pub latency_us: i32,
}

/// Requests a CPU wake-up latency limit of `latency_us` (0 = never sleep
/// deeper than polling) for as long as the returned guard lives. Needs root
/// (the file is mode 600). Not real-time safe; call before the loops.
pub fn request_cpu_dma_latency(latency_us: i32) -> Result<CpuDmaLatency, String> {
    use std::io::Write as _;
    let path = "/dev/cpu_dma_latency";
    let mut f = std::fs::OpenOptions::new()
        .write(true)
        .open(path)
        .map_err(|e| format!("cpu_dma_latency_us: {path}: {e}"))?;
    // The kernel takes a binary s32 (or a hex string); binary is unambiguous.
    f.write_all(&latency_us.to_ne_bytes())
        .map_err(|e| format!("cpu_dma_latency_us: writing {path}: {e}"))?;
    Ok(CpuDmaLatency {
        _file: f,
        latency_us,
    })
}

/// Applies the knobs that can be set from outside to every thread of
/// another process `pid` (the logger, which runs no loop of ours): CPU
/// affinity (`sched_setaffinity` on each `/proc/PID/task/*`) and timer slack
/// (`/proc/PID/timerslack_ns`, needs CAP_SYS_NICE for another process).
/// Priority, spin and mlockall are not applied (the logger is never
/// real-time; `TimingSpec::validate` rejects them for it). Never fails:
/// refusals become warnings. Not real-time safe.
pub fn apply_to_process(pid: u32, knobs: &RtKnobs) -> RtObtained {
    let mut warnings = Vec::new();
    let tids: Vec<i32> = std::fs::read_dir(format!("/proc/{pid}/task"))
        .map(|d| {
            d.filter_map(|e| e.ok()?.file_name().to_str()?.parse().ok())
                .collect()
        })
        .unwrap_or_else(|_| vec![pid as i32]);
    if let Some(cpus) = &knobs.cpus {
        let online = unsafe { libc::sysconf(libc::_SC_NPROCESSORS_CONF) }.max(1) as usize;
        let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
        let usable: Vec<usize> = cpus
            .iter()
            .copied()
            .filter(|&c| c < online && c < libc::CPU_SETSIZE as usize)
            .collect();
        for &c in &usable {
            unsafe { libc::CPU_SET(c, &mut set) };
        }
        if usable.len() < cpus.len() {
            warnings.push(format!(
                "cpus: some of {cpus:?} do not exist (this machine has {online}); ignored"
            ));
        }
        if usable.is_empty() {
            warnings.push("cpus: no usable CPU in the list; running unpinned".into());
        } else {
            for &tid in &tids {
                let rc = unsafe {
                    libc::sched_setaffinity(tid, std::mem::size_of::<libc::cpu_set_t>(), &set)
                };
                if rc != 0 {
                    warnings.push(format!(
                        "cpus: sched_setaffinity(thread {tid}, {cpus:?}) refused: {}",
                        os_error()
                    ));
                }
            }
        }
    }
    if let Some(slack) = knobs.timer_slack_ns {
        for &tid in &tids {
            match std::fs::write(
                format!("/proc/{pid}/task/{tid}/timerslack_ns"),
                slack.max(1).to_string(),
            ) {
                // A thread that ended meanwhile needs no slack.
                Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
                    warnings.push(format!("timer_slack_ns: thread {tid}: {e}"));
                    break;
                }
                _ => {}
            }
        }
    }
    // What the main thread has now.
    let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
    let rc = unsafe {
        libc::sched_getaffinity(pid as i32, std::mem::size_of::<libc::cpu_set_t>(), &mut set)
    };
    let cpus = if rc == 0 {
        (0..libc::CPU_SETSIZE as usize)
            .filter(|&c| unsafe { libc::CPU_ISSET(c, &set) })
            .collect()
    } else {
        Vec::new()
    };
    let policy = unsafe { libc::sched_getscheduler(pid as i32) };
    let timer_slack_ns = std::fs::read_to_string(format!("/proc/{pid}/timerslack_ns"))
        .ok()
        .and_then(|t| t.trim().parse().ok())
        .unwrap_or(0);
    RtObtained {
        sched_policy: policy_name(policy).to_string(),
        rt_priority: None,
        cpus,
        mlockall: false,
        timer_slack_ns,
        spin_us: 0,
        warnings,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::alloc_count::thread_allocations;

    const P: u64 = 1_000_000; // 1 ms

    fn timer_at(start: u64, now: u64) -> (MockClock, PeriodicTimer<MockClock>) {
        let clock = MockClock::new(now);
        let timer = PeriodicTimer::with_clock(clock.clone(), start, P);
        (clock, timer)
    }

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

    #[test]
    fn knobs_validate_names_the_field() {
        assert!(RtKnobs::default().validate().is_ok());
        let e = RtKnobs {
            rt_priority: Some(150),
            ..Default::default()
        }
        .validate()
        .unwrap_err();
        assert!(e.starts_with("rt_priority:"), "{e}");
        let e = RtKnobs {
            cpus: Some(vec![]),
            ..Default::default()
        }
        .validate()
        .unwrap_err();
        assert!(e.starts_with("cpus:"), "{e}");
        let e = RtKnobs {
            timer_slack_ns: Some(0),
            ..Default::default()
        }
        .validate()
        .unwrap_err();
        assert!(e.starts_with("timer_slack_ns:"), "{e}");
        let e = RtKnobs {
            spin_us: 1_000_000,
            ..Default::default()
        }
        .validate()
        .unwrap_err();
        assert!(e.starts_with("spin_us:"), "{e}");
    }

    #[test]
    fn knobs_deserialize_and_reject_unknown_fields() {
        let k: RtKnobs =
            toml::from_str("rt_priority = 80\ncpus = [1]\nmlockall = true\nspin_us = 150").unwrap();
        assert_eq!(k.rt_priority, Some(80));
        assert_eq!(k.cpus, Some(vec![1]));
        assert!(k.mlockall);
        assert_eq!(k.spin_us, 150);
        assert_eq!(k.timer_slack_ns, None);
        assert!(toml::from_str::<RtKnobs>("rt_prio = 80").is_err());
    }

    /// Runs in a child thread so the priority/affinity changes do not leak
    /// into other tests (both are per-thread on Linux).
    #[test]
    fn apply_never_fails_and_reports_what_it_got() {
        std::thread::spawn(|| {
            let before = current_cpus();
            assert!(!before.is_empty());
            // an impossible CPU and a priority out of range: warnings, no panic
            let k = RtKnobs {
                rt_priority: Some(1000),
                cpus: Some(vec![4000]),
                mlockall: false,
                timer_slack_ns: Some(1),
                spin_us: 0,
            };
            let got = apply(&k);
            assert!(
                got.warnings.iter().any(|w| w.starts_with("rt_priority:")),
                "{:?}",
                got.warnings
            );
            assert!(
                got.warnings.iter().any(|w| w.starts_with("cpus:")),
                "{:?}",
                got.warnings
            );
            assert_eq!(
                got.cpus, before,
                "failed pinning must leave affinity unchanged"
            );
            assert_eq!(got.rt_priority, None);
            assert_eq!(got.sched_policy, "SCHED_OTHER");
            assert_eq!(got.timer_slack_ns, 1, "timer slack needs no privilege");

            // pin to the first allowed CPU: always permitted for one's own thread
            let first = before[0];
            let got = apply(&RtKnobs {
                cpus: Some(vec![first]),
                ..Default::default()
            });
            assert!(got.warnings.is_empty(), "{:?}", got.warnings);
            assert_eq!(got.cpus, vec![first]);

            // SCHED_FIFO may or may not be allowed; either way it must be coherent
            let got = apply(&RtKnobs {
                rt_priority: Some(10),
                ..Default::default()
            });
            match got.rt_priority {
                Some(p) => {
                    assert_eq!(p, 10);
                    assert_eq!(got.sched_policy, "SCHED_FIFO");
                    assert!(got.warnings.is_empty());
                }
                None => assert!(got.warnings.iter().any(|w| w.starts_with("rt_priority:"))),
            }
        })
        .join()
        .unwrap();
    }
}
