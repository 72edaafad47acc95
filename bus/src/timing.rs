//! Loop timing statistics, deadline-miss bookkeeping and the overrun policy.
//!
//! All histograms are HDR histograms in **nanoseconds** (1 ns .. 10 s, 3
//! significant digits), allocated once in [`LoopStats::new`]. Recording
//! saturates values above 10 s to 10 s instead of growing the histogram, so
//! recording never allocates. Reports convert to **microseconds** (`f64`).
//!
//! Definitions (as cyclictest / Simulink Real-Time / ros2_control use them):
//! - wake lateness: `wake − deadline` of each executed cycle;
//! - execution time (TET): `end − wake` of each executed cycle;
//! - period jitter: `|actual spacing − nominal spacing|` between consecutive
//!   executed cycles, i.e. `|(wake_k − wake_j) − (k − j)·period|`. Skipped
//!   cycles are already counted as misses, so they do not also show up as a
//!   whole period of "jitter";
//! - deadline misses: see [`crate::rt::PeriodicTimer`] (a cycle misses when its
//!   work ends after the next deadline; every skipped release is one miss);
//! - end-to-end latency: whatever the process measures as sensor-to-actuation
//!   (typically `now − header.plant_stamp_ns`), via [`LoopStats::record_e2e_latency_ns`].

use std::fmt;
use std::str::FromStr;

use hdrhistogram::Histogram;
use serde::{Deserialize, Serialize};

use crate::rt::CycleTiming;
use hil_core::msg::{Header, Percentiles, TimingReport};
use hil_core::topology::TaskId;

/// Largest value a histogram tracks [ns]; larger values are recorded as this.
pub const HIST_MAX_NS: u64 = 10_000_000_000;
const HIST_SIGFIG: u8 = 3;

/// What to do when cycles overrun their deadline.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum OverrunPolicy {
    /// Count misses, never stop.
    #[default]
    Ignore,
    /// Halt once more than this many deadlines in a row were missed.
    Tolerate(u64),
    /// Halt on the first missed deadline (after the start-up grace).
    Halt,
}

impl FromStr for OverrunPolicy {
    type Err = String;

    /// Parses `"ignore"`, `"halt"`, `"tolerate N"` or `"tolerate:N"` (case-insensitive).
    fn from_str(s: &str) -> Result<Self, String> {
        let t = s.trim().to_ascii_lowercase();
        match t.as_str() {
            "ignore" => return Ok(OverrunPolicy::Ignore),
            "halt" => return Ok(OverrunPolicy::Halt),
            _ => {}
        }
        if let Some(rest) = t.strip_prefix("tolerate") {
            let n = rest.trim_start_matches([' ', ':', '=']).trim();
            return n
                .parse::<u64>()
                .map(OverrunPolicy::Tolerate)
                .map_err(|_| format!("overrun policy: \"{s}\": expected \"tolerate N\" with N a non-negative integer"));
        }
        Err(format!(
            "overrun policy: \"{s}\": expected \"ignore\", \"tolerate N\" or \"halt\""
        ))
    }
}

impl fmt::Display for OverrunPolicy {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            OverrunPolicy::Ignore => f.write_str("ignore"),
            OverrunPolicy::Tolerate(n) => write!(f, "tolerate {n}"),
            OverrunPolicy::Halt => f.write_str("halt"),
        }
    }
}

impl Serialize for OverrunPolicy {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

impl<'de> Deserialize<'de> for OverrunPolicy {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let s = String::deserialize(d)?;
        s.parse().map_err(serde::de::Error::custom)
    }
}

/// Verdict of [`LoopStats::on_cycle_end`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OverrunAction {
    Continue,
    /// The policy says stop; `cycle` is the cycle that broke it.
    Halt {
        cycle: u64,
    },
}

fn new_hist() -> Histogram<u64> {
    Histogram::new_with_bounds(1, HIST_MAX_NS, HIST_SIGFIG)
        .expect("static histogram bounds are valid")
}

/// min/p50/p99/p99.9/max of a ns histogram, in µs. Real-time safe (one pass
/// over the counts, no allocation).
pub fn percentiles_us(h: &Histogram<u64>) -> Percentiles {
    if h.is_empty() {
        return Percentiles::default();
    }
    let mut q = [0u64; 3];
    for (slot, v) in q.iter_mut().zip(h.value_at_quantiles([0.5, 0.99, 0.999])) {
        *slot = v;
    }
    let us = |ns: u64| ns as f64 / 1000.0;
    Percentiles {
        min: us(h.min()),
        p50: us(q[0]),
        p99: us(q[1]),
        p999: us(q[2]),
        max: us(h.max()),
    }
}

/// Timing statistics of one periodic loop. Create before the loop (allocates
/// about 1 MB of histogram counts); every other method is real-time safe.
#[derive(Debug, Clone)]
pub struct LoopStats {
    period_ns: u64,
    policy: OverrunPolicy,
    grace_cycles: u64,
    wake_late: Histogram<u64>,
    exec: Histogram<u64>,
    period_jitter: Histogram<u64>,
    e2e_latency: Histogram<u64>,
    cycles: u64,
    deadline_misses: u64,
    grace_misses: u64,
    consecutive_misses: u64,
    max_consecutive_misses: u64,
    rejected_messages: u64,
    send_failures: u64,
    receive_failures: u64,
    cycle_allocations: u64,
    /// (cycle, wake_ns) of the previous executed cycle, for the jitter.
    prev: Option<(u64, u64)>,
}

impl LoopStats {
    /// Statistics for a loop of nominal period `period_ns`, overrun policy
    /// [`OverrunPolicy::Ignore`] and no grace.
    pub fn new(period_ns: u64) -> Self {
        Self {
            period_ns,
            policy: OverrunPolicy::Ignore,
            grace_cycles: 0,
            wake_late: new_hist(),
            exec: new_hist(),
            period_jitter: new_hist(),
            e2e_latency: new_hist(),
            cycles: 0,
            deadline_misses: 0,
            grace_misses: 0,
            consecutive_misses: 0,
            max_consecutive_misses: 0,
            rejected_messages: 0,
            send_failures: 0,
            receive_failures: 0,
            cycle_allocations: 0,
            prev: None,
        }
    }

    /// Sets the overrun policy and a start-up grace: during the first
    /// `grace_cycles` executed cycles, misses are counted only in
    /// [`grace_misses`](Self::grace_misses) — not in `deadline_misses`, not in
    /// the consecutive-miss run, and never halt (first cycles page-fault,
    /// connect ports, warm caches). Their timings still go into the
    /// histograms: the numbers stay honest.
    pub fn with_overrun_policy(mut self, policy: OverrunPolicy, grace_cycles: u64) -> Self {
        self.policy = policy;
        self.grace_cycles = grace_cycles;
        self
    }

    pub fn period_ns(&self) -> u64 {
        self.period_ns
    }
    pub fn policy(&self) -> OverrunPolicy {
        self.policy
    }
    pub fn cycles(&self) -> u64 {
        self.cycles
    }
    pub fn deadline_misses(&self) -> u64 {
        self.deadline_misses
    }
    pub fn grace_misses(&self) -> u64 {
        self.grace_misses
    }
    pub fn consecutive_misses(&self) -> u64 {
        self.consecutive_misses
    }
    pub fn max_consecutive_misses(&self) -> u64 {
        self.max_consecutive_misses
    }
    pub fn rejected_messages(&self) -> u64 {
        self.rejected_messages
    }
    pub fn cycle_allocations(&self) -> u64 {
        self.cycle_allocations
    }
    pub fn wake_late_hist(&self) -> &Histogram<u64> {
        &self.wake_late
    }
    pub fn exec_hist(&self) -> &Histogram<u64> {
        &self.exec
    }
    pub fn period_jitter_hist(&self) -> &Histogram<u64> {
        &self.period_jitter
    }
    pub fn e2e_latency_hist(&self) -> &Histogram<u64> {
        &self.e2e_latency
    }

    /// Records one executed cycle and applies the overrun policy. Real-time safe.
    pub fn on_cycle_end(&mut self, t: &CycleTiming) -> OverrunAction {
        self.cycles += 1;
        self.wake_late.saturating_record(t.lateness_ns());
        self.exec.saturating_record(t.exec_ns());
        if let Some((prev_cycle, prev_wake)) = self.prev {
            let actual = t.wake_ns as i128 - prev_wake as i128;
            let nominal = (t.cycle as i128 - prev_cycle as i128) * self.period_ns as i128;
            let jitter = (actual - nominal).unsigned_abs().min(u64::MAX as u128) as u64;
            self.period_jitter.saturating_record(jitter);
        }
        self.prev = Some((t.cycle, t.wake_ns));

        if self.cycles <= self.grace_cycles {
            self.grace_misses += t.missed_deadlines;
            return OverrunAction::Continue;
        }
        if t.missed_deadlines > 0 {
            self.deadline_misses += t.missed_deadlines;
            self.consecutive_misses += t.missed_deadlines;
            self.max_consecutive_misses = self.max_consecutive_misses.max(self.consecutive_misses);
        } else {
            self.consecutive_misses = 0;
        }
        let halt = match self.policy {
            OverrunPolicy::Ignore => false,
            OverrunPolicy::Tolerate(n) => self.consecutive_misses > n,
            OverrunPolicy::Halt => t.missed_deadlines > 0,
        };
        if halt {
            OverrunAction::Halt { cycle: t.cycle }
        } else {
            OverrunAction::Continue
        }
    }

    /// Records one end-to-end (sensor-to-actuation) latency [ns]. Real-time safe.
    #[inline]
    pub fn record_e2e_latency_ns(&mut self, latency_ns: u64) {
        self.e2e_latency.saturating_record(latency_ns);
    }

    /// Adds one cycle's port counters. Real-time safe.
    #[inline]
    pub fn add_io(&mut self, io: &IoCounters) {
        self.rejected_messages += io.rejected;
        self.send_failures += io.send_failures;
        self.receive_failures += io.receive_failures;
    }

    pub fn send_failures(&self) -> u64 {
        self.send_failures
    }
    pub fn receive_failures(&self) -> u64 {
        self.receive_failures
    }

    /// Counts messages rejected by [`hil_core::msg::Validate`]. Real-time safe.
    #[inline]
    pub fn add_rejected(&mut self, n: u64) {
        self.rejected_messages += n;
    }

    /// Adds heap allocations counted inside a steady-state cycle. Real-time safe.
    #[inline]
    pub fn add_cycle_allocations(&mut self, n: u64) {
        self.cycle_allocations += n;
    }

    /// The statistics so far as a bus message. Real-time safe, but not free:
    /// four vectorised passes over the histogram counts, ≈ 10 µs here — call
    /// it about once per second, not every cycle.
    pub fn report(&self, header: Header, process: TaskId, is_final: bool) -> TimingReport {
        TimingReport {
            header,
            process: process as u32,
            is_final: is_final as u32,
            cycles: self.cycles,
            deadline_misses: self.deadline_misses,
            max_consecutive_misses: self.max_consecutive_misses,
            rejected_messages: self.rejected_messages,
            send_failures: self.send_failures,
            receive_failures: self.receive_failures,
            cycle_allocations: self.cycle_allocations,
            wake_late_us: percentiles_us(&self.wake_late),
            exec_us: percentiles_us(&self.exec),
            period_jitter_us: percentiles_us(&self.period_jitter),
            e2e_latency_us: percentiles_us(&self.e2e_latency),
        }
    }
}

/// What one cycle's ports counted (messages rejected by validation — bus
/// and rig control —, failed sends and receives); added to [`LoopStats`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct IoCounters {
    pub rejected: u64,
    pub send_failures: u64,
    pub receive_failures: u64,
}

/// The per-process timing object of summary.json.
///
/// ```json
/// { "cycles": 0, "deadline_misses": 0, "max_consecutive_misses": 0,
///   "rejected_messages": 0, "cycle_allocations": 0,
///   "wake_late_us": {"min":0,"p50":0,"p99":0,"p999":0,"max":0},
///   "exec_us": {..}, "period_jitter_us": {..}, "e2e_latency_us": {..} | null }
/// ```
/// `e2e_latency_us` is `null` when the process recorded no latency (all zero:
/// a real latency is never exactly 0 ns).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct TimingSummary {
    pub cycles: u64,
    pub deadline_misses: u64,
    pub max_consecutive_misses: u64,
    pub rejected_messages: u64,
    /// Sends (and lockstep notifications) that failed.
    #[serde(default)]
    pub send_failures: u64,
    /// Receives that failed (the subscriber was drained no further that cycle).
    #[serde(default)]
    pub receive_failures: u64,
    pub cycle_allocations: u64,
    pub wake_late_us: Percentiles,
    pub exec_us: Percentiles,
    pub period_jitter_us: Percentiles,
    pub e2e_latency_us: Option<Percentiles>,
}

impl From<&TimingReport> for TimingSummary {
    fn from(r: &TimingReport) -> Self {
        let e2e = r.e2e_latency_us;
        let e2e_recorded = e2e.max != 0.0 || e2e.min != 0.0;
        Self {
            cycles: r.cycles,
            deadline_misses: r.deadline_misses,
            max_consecutive_misses: r.max_consecutive_misses,
            rejected_messages: r.rejected_messages,
            send_failures: r.send_failures,
            receive_failures: r.receive_failures,
            cycle_allocations: r.cycle_allocations,
            wake_late_us: r.wake_late_us,
            exec_us: r.exec_us,
            period_jitter_us: r.period_jitter_us,
            e2e_latency_us: e2e_recorded.then_some(e2e),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rt::{Clock, MockClock, PeriodicTimer};
    use hil_core::alloc_count::thread_allocations;

    const P: u64 = 1_000_000;

    fn ct(cycle: u64, late: u64, exec: u64, missed: u64) -> CycleTiming {
        let deadline_ns = cycle * P;
        CycleTiming {
            cycle,
            deadline_ns,
            wake_ns: deadline_ns + late,
            end_ns: deadline_ns + late + exec,
            missed_deadlines: missed,
        }
    }

    #[test]
    fn policy_parses_all_spellings() {
        assert_eq!("ignore".parse(), Ok(OverrunPolicy::Ignore));
        assert_eq!(" Halt ".parse(), Ok(OverrunPolicy::Halt));
        assert_eq!("tolerate 5".parse(), Ok(OverrunPolicy::Tolerate(5)));
        assert_eq!("tolerate:5".parse(), Ok(OverrunPolicy::Tolerate(5)));
        assert_eq!("tolerate=0".parse(), Ok(OverrunPolicy::Tolerate(0)));
        assert!("tolerate".parse::<OverrunPolicy>().is_err());
        assert!("tolerate -1".parse::<OverrunPolicy>().is_err());
        assert!("stop"
            .parse::<OverrunPolicy>()
            .unwrap_err()
            .contains("\"stop\""));
        for p in [
            OverrunPolicy::Ignore,
            OverrunPolicy::Tolerate(3),
            OverrunPolicy::Halt,
        ] {
            assert_eq!(p.to_string().parse(), Ok(p), "Display must round-trip");
        }
    }

    #[test]
    fn policy_serde_uses_strings() {
        #[derive(Deserialize, Serialize)]
        struct T {
            overrun: OverrunPolicy,
        }
        let t: T = toml::from_str("overrun = \"tolerate:4\"").unwrap();
        assert_eq!(t.overrun, OverrunPolicy::Tolerate(4));
        assert_eq!(
            serde_json::to_string(&t).unwrap(),
            r#"{"overrun":"tolerate 4"}"#
        );
        assert!(toml::from_str::<T>("overrun = \"sometimes\"").is_err());
    }

    #[test]
    fn misses_and_consecutive_runs() {
        let mut s = LoopStats::new(P);
        assert_eq!(s.on_cycle_end(&ct(0, 10, 100, 0)), OverrunAction::Continue);
        s.on_cycle_end(&ct(1, 10, 100, 1)); // skips cycle 2
        s.on_cycle_end(&ct(3, 10, 100, 2)); // skips 4, 5
        assert_eq!(s.consecutive_misses(), 3);
        s.on_cycle_end(&ct(6, 10, 100, 0));
        assert_eq!(s.consecutive_misses(), 0);
        s.on_cycle_end(&ct(7, 10, 100, 1));
        assert_eq!(s.cycles(), 5);
        assert_eq!(s.deadline_misses(), 4);
        assert_eq!(s.max_consecutive_misses(), 3);
    }

    #[test]
    fn tolerate_halts_only_beyond_n_consecutive() {
        let mut s = LoopStats::new(P).with_overrun_policy(OverrunPolicy::Tolerate(2), 0);
        assert_eq!(s.on_cycle_end(&ct(0, 0, 10, 1)), OverrunAction::Continue);
        assert_eq!(s.on_cycle_end(&ct(2, 0, 10, 1)), OverrunAction::Continue);
        assert_eq!(
            s.on_cycle_end(&ct(4, 0, 10, 0)),
            OverrunAction::Continue,
            "a clean cycle resets the run"
        );
        assert_eq!(s.on_cycle_end(&ct(5, 0, 10, 1)), OverrunAction::Continue);
        assert_eq!(s.on_cycle_end(&ct(7, 0, 10, 1)), OverrunAction::Continue);
        assert_eq!(
            s.on_cycle_end(&ct(9, 0, 10, 1)),
            OverrunAction::Halt { cycle: 9 }
        );
    }

    #[test]
    fn halt_and_ignore() {
        let mut s = LoopStats::new(P).with_overrun_policy(OverrunPolicy::Halt, 0);
        assert_eq!(s.on_cycle_end(&ct(0, 0, 10, 0)), OverrunAction::Continue);
        assert_eq!(
            s.on_cycle_end(&ct(1, 0, 10, 1)),
            OverrunAction::Halt { cycle: 1 }
        );
        let mut s = LoopStats::new(P);
        for k in 0..100 {
            assert_eq!(
                s.on_cycle_end(&ct(2 * k, 0, 10, 1)),
                OverrunAction::Continue
            );
        }
        assert_eq!(s.deadline_misses(), 100);
    }

    #[test]
    fn grace_cycles_do_not_count_or_halt() {
        let mut s = LoopStats::new(P).with_overrun_policy(OverrunPolicy::Halt, 3);
        assert_eq!(s.on_cycle_end(&ct(0, 0, 10, 2)), OverrunAction::Continue);
        assert_eq!(s.on_cycle_end(&ct(3, 0, 10, 1)), OverrunAction::Continue);
        assert_eq!(s.on_cycle_end(&ct(5, 0, 10, 0)), OverrunAction::Continue);
        assert_eq!(s.grace_misses(), 3);
        assert_eq!(s.deadline_misses(), 0);
        assert_eq!(s.max_consecutive_misses(), 0);
        assert_eq!(
            s.wake_late_hist().len(),
            3,
            "grace cycles still recorded in histograms"
        );
        assert_eq!(
            s.on_cycle_end(&ct(6, 0, 10, 1)),
            OverrunAction::Halt { cycle: 6 }
        );
    }

    #[test]
    fn jitter_is_deviation_from_nominal_spacing() {
        let mut s = LoopStats::new(P);
        s.on_cycle_end(&ct(0, 0, 10, 0));
        s.on_cycle_end(&ct(1, 30_000, 10, 0)); // 30 µs late → spacing P+30µs
        s.on_cycle_end(&ct(2, 0, 10, 1)); // on time again → spacing P−30µs
        s.on_cycle_end(&ct(4, 0, 10, 0)); // after a skip: spacing 2P, nominal 2P → 0
        let h = s.period_jitter_hist();
        assert_eq!(h.len(), 3);
        assert_eq!(h.max(), h.highest_equivalent(30_000));
        assert_eq!(h.min(), 0);
    }

    #[test]
    fn report_percentiles_in_us() {
        let mut s = LoopStats::new(P);
        for k in 0..1000u64 {
            // lateness 1..=1000 µs
            s.on_cycle_end(&ct(k, (k + 1) * 1000, 50_000, 0));
        }
        s.record_e2e_latency_ns(250_000);
        s.add_rejected(2);
        s.add_cycle_allocations(1);
        let h = Header {
            session_id: 7,
            tick: 1000,
            ..Default::default()
        };
        let r = s.report(h, TaskId::Actuator, true);
        assert_eq!(r.header, h);
        assert_eq!(r.process, TaskId::Actuator as u32);
        assert_eq!(r.is_final, 1);
        assert_eq!(r.cycles, 1000);
        assert_eq!(r.rejected_messages, 2);
        assert_eq!(r.cycle_allocations, 1);
        let close = |a: f64, b: f64| (a - b).abs() <= b * 0.002 + 1e-9;
        assert!(close(r.wake_late_us.min, 1.0), "{:?}", r.wake_late_us);
        assert!(close(r.wake_late_us.p50, 500.0), "{:?}", r.wake_late_us);
        assert!(close(r.wake_late_us.p99, 990.0), "{:?}", r.wake_late_us);
        assert!(close(r.wake_late_us.p999, 999.0), "{:?}", r.wake_late_us);
        assert!(close(r.wake_late_us.max, 1000.0), "{:?}", r.wake_late_us);
        assert!(close(r.exec_us.p50, 50.0));
        assert!(close(r.e2e_latency_us.max, 250.0));
        // empty histograms report zeros, not garbage
        let r0 = LoopStats::new(P).report(Header::default(), TaskId::Plant, false);
        assert_eq!(r0.exec_us, Percentiles::default());
    }

    #[test]
    fn values_beyond_range_saturate() {
        let mut s = LoopStats::new(P);
        s.record_e2e_latency_ns(u64::MAX);
        assert_eq!(s.e2e_latency_hist().len(), 1);
        assert!(s.e2e_latency_hist().max() >= HIST_MAX_NS);
    }

    #[test]
    fn recording_and_reporting_do_not_allocate() {
        let clock = MockClock::new(0);
        let mut timer = PeriodicTimer::with_clock(clock.clone(), 0, P);
        let mut s = LoopStats::new(P).with_overrun_policy(OverrunPolicy::Tolerate(10), 5);
        let before = thread_allocations();
        for k in 0..5000u64 {
            timer.wait_next();
            clock.advance_ns(if k % 97 == 0 {
                3 * P
            } else {
                1000 + k % 500_000
            });
            let t = timer.end_cycle().unwrap();
            std::hint::black_box(s.on_cycle_end(&t));
            s.record_e2e_latency_ns(clock.now_ns() % 7_000_000);
            s.record_e2e_latency_ns(u64::MAX); // saturating path too
            s.add_rejected(1);
            if k % 1000 == 0 {
                std::hint::black_box(s.report(Header::default(), TaskId::Plant, false));
            }
        }
        assert_eq!(thread_allocations(), before, "the real-time path allocated");
        assert!(s.deadline_misses() > 0);
    }

    #[test]
    fn summary_json_shape() {
        let mut s = LoopStats::new(P);
        s.on_cycle_end(&ct(0, 1000, 2000, 0));
        let r = s.report(Header::default(), TaskId::Plant, true);
        let sum = TimingSummary::from(&r);
        assert_eq!(sum.e2e_latency_us, None);
        let v: serde_json::Value = serde_json::to_value(sum).unwrap();
        for key in [
            "cycles",
            "deadline_misses",
            "max_consecutive_misses",
            "rejected_messages",
            "wake_late_us",
            "exec_us",
            "period_jitter_us",
        ] {
            assert!(v.get(key).is_some(), "missing {key}");
        }
        for key in ["min", "p50", "p99", "p999", "max"] {
            assert!(
                v["wake_late_us"][key].is_number(),
                "missing wake_late_us.{key}"
            );
        }
        assert!(v["e2e_latency_us"].is_null());
        s.record_e2e_latency_ns(5000);
        let sum = TimingSummary::from(&s.report(Header::default(), TaskId::Plant, true));
        assert!(sum.e2e_latency_us.is_some());
    }
}
