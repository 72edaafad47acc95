//! The bare loop: the OS floor of a 1 kHz absolute-deadline loop, and the
//! 1 µs histograms (the way cyclictest reports them) the bench keeps.

use hdrhistogram::Histogram;
use hil_bus::rt::{self, now_ns, PeriodicTimer, RtKnobs, RtObtained, WakeLog};
use hil_bus::services;
use hil_bus::shutdown;
use hil_bus::timing::{percentiles_us, LoopStats};
use hil_core::msg::Percentiles;
use serde::Serialize;

/// Period of the bare loop: 1 kHz, like the plant and actuator loops [ns].
pub const BARE_LOOP_PERIOD_NS: u64 = services::PLANT_PERIOD_NS;

/// Where the floor beside the rig is released, past each whole millisecond
/// [ns]: mid-way between the actuator (600 µs) and the plant's next tick
/// (1000 µs) at the rig's default phases.
pub const BESIDE_PHASE_NS: u64 = 800_000;

/// Result of [`bare_loop`].
///
/// ```json
/// {"cycles":10000,"deadline_misses":0,"max_consecutive_misses":0,
///  "wake_late_us":{"min":..,"p50":..,"p99":..,"p999":..,"max":..},
///  "rt":{"sched_policy":"SCHED_FIFO","rt_priority":80,...,"warnings":[]}}
/// ```
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BareLoopResult {
    /// Cycles executed. `cycles + deadline_misses` = the deadlines in the
    /// measured span (`round(seconds · 1000)`), since every skipped release
    /// counts as one miss (unless ended early by a shutdown request).
    pub cycles: u64,
    /// Deadlines missed (a wake more than one period late skips releases; see
    /// [`PeriodicTimer`]).
    pub deadline_misses: u64,
    /// Longest run of consecutive missed deadlines.
    pub max_consecutive_misses: u64,
    /// Wake-up lateness `now − deadline` (as cyclictest) [µs].
    pub wake_late_us: Percentiles,
    /// What the OS granted the measuring thread (priority, affinity, mlockall,
    /// timer slack, spin tail) and one warning per refused request.
    pub rt: RtObtained,
    /// Wake-up lateness in 1 µs buckets (`[[µs, count], ..]`, non-empty only).
    pub histogram_us: HistogramUs,
    /// Every cycle's lateness, for the timeline figure (not in the JSON).
    #[serde(skip)]
    pub wake_log: WakeLog,
}

/// Runs a cyclictest-like periodic loop at 1 kHz for `seconds` and measures
/// its wake-up lateness and deadline misses.
///
/// The loop runs in a thread of its own, which applies `knobs` with
/// [`rt::apply`] first (SCHED_FIFO priority, affinity and timer slack are per
/// thread, so the caller's thread is left as it was; `mlockall` is per
/// process and stays in effect). Deadlines are absolute
/// (`start + k · 1 ms`, [`PeriodicTimer`]); with `knobs.spin_us > 0` the last
/// `spin_us` before each deadline are busy-waited. The cycle does no work, so
/// a cycle misses only when it wakes more than one period late.
///
/// Ends early (with what it measured so far) when a shutdown was requested
/// ([`hil_bus::shutdown`], Ctrl-C). `seconds <= 0` (or NaN) measures nothing.
pub fn bare_loop(seconds: f64, knobs: &RtKnobs) -> BareLoopResult {
    let deadlines = seconds_to_cycles(seconds);
    let thread_knobs = knobs.clone();
    let spawned = std::thread::Builder::new()
        .name("bench-bare-loop".into())
        .spawn(move || run_bare_loop(deadlines, &thread_knobs));
    match spawned {
        Ok(handle) => handle
            .join()
            .unwrap_or_else(|panic| std::panic::resume_unwind(panic)),
        // Could not start a thread (resource limits): measure on this one.
        Err(_) => run_bare_loop(deadlines, knobs),
    }
}

/// The span a floor beside a run measures: the run's own seconds, from its
/// start (CLOCK_MONOTONIC [ns], set once the run publishes it:
/// [`rig_run::orchestrate::RunOptions::start_notice`]; 0 until then) for
/// `span_ns`. The cycles before it (the rig spawning its processes, in
/// this very process) and after it (the run's read-back) are not the
/// run's and not measured.
#[derive(Debug, Clone)]
pub struct BesideWindow {
    pub start_ns: std::sync::Arc<std::sync::atomic::AtomicU64>,
    pub span_ns: u64,
}

impl BesideWindow {
    /// The window once its start is known: `[start, end)` [ns].
    fn span(&self) -> Option<(u64, u64)> {
        let s = self.start_ns.load(std::sync::atomic::Ordering::Acquire);
        (s != 0).then(|| (s, s + self.span_ns))
    }
}

/// A bare loop beside something else (the rig's realtime run): started now
/// in a thread of its own with `knobs`, it runs until `stop` is set, the
/// `window` has passed, or `max_seconds`; join the handle for its result.
/// Run on the rig's loops' CPU one priority above the plant, host stalls
/// hit it as they hit the plant, in the same seconds: the floor of that
/// very run (with `window`, only the cycles in it are measured). Its
/// releases are [`BESIDE_PHASE_NS`] past each whole millisecond, where the
/// rig releases no loop (it starts on a whole millisecond,
/// [`rig_run::orchestrate::START_GRID_NS`]), so that it does not delay the
/// plant it is compared with.
pub fn bare_loop_beside(
    max_seconds: f64,
    knobs: &RtKnobs,
    stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
    window: Option<BesideWindow>,
) -> std::io::Result<std::thread::JoinHandle<BareLoopResult>> {
    let deadlines = seconds_to_cycles(max_seconds);
    let knobs = knobs.clone();
    std::thread::Builder::new()
        .name("bench-bare-beside".into())
        .spawn(move || {
            run_bare_loop_until(
                deadlines,
                &knobs,
                Some(BESIDE_PHASE_NS),
                window.as_ref(),
                &|| stop.load(std::sync::atomic::Ordering::Relaxed),
            )
        })
}

/// The loop's first release: a period after `now` (the set-up is not
/// measured), at `phase` past a whole millisecond when given [ns].
fn first_release(now: u64, phase: Option<u64>) -> u64 {
    let first = now + BARE_LOOP_PERIOD_NS;
    match phase {
        Some(p) => first.next_multiple_of(rig_run::orchestrate::START_GRID_NS) + p,
        None => first,
    }
}

pub(crate) fn seconds_to_cycles(seconds: f64) -> u64 {
    if seconds.is_finite() && seconds > 0.0 {
        (seconds * 1e9 / BARE_LOOP_PERIOD_NS as f64).round() as u64
    } else {
        0
    }
}

fn run_bare_loop(deadlines: u64, knobs: &RtKnobs) -> BareLoopResult {
    run_bare_loop_until(deadlines, knobs, None, None, &|| false)
}

/// The loop; `stop` is checked once per cycle (a relaxed atomic load);
/// `phase`: its releases that far past each whole millisecond [ns];
/// `window`: only its cycles are measured, and the loop ends after it.
fn run_bare_loop_until(
    deadlines: u64,
    knobs: &RtKnobs,
    phase: Option<u64>,
    window: Option<&BesideWindow>,
    stop: &dyn Fn() -> bool,
) -> BareLoopResult {
    let mut wake_log = WakeLog::with_capacity(deadlines.min(rt::WAKE_LOG_CAPACITY as u64) as usize);
    let rt = rt::apply(knobs);
    let mut stats = LoopStats::new(BARE_LOOP_PERIOD_NS);
    if deadlines > 0 {
        let mut timer = PeriodicTimer::new(first_release(now_ns(), phase), BARE_LOOP_PERIOD_NS);
        timer.set_spin_ns(knobs.spin_ns());
        loop {
            timer.wait_next();
            let Some(mut t) = timer.end_cycle() else {
                break;
            };
            // Releases skipped past the end of the span are not this loop's
            // misses (a very late last wake would otherwise overshoot).
            t.missed_deadlines = t.missed_deadlines.min(deadlines - (t.cycle + 1));
            let span = window.map(BesideWindow::span);
            let measured = match span {
                None => true,
                Some(None) => false,
                Some(Some((from, until))) => {
                    // Releases skipped past the window's end are not its misses.
                    let left = until.saturating_sub(t.deadline_ns + 1) / BARE_LOOP_PERIOD_NS;
                    t.missed_deadlines = t.missed_deadlines.min(left);
                    (from..until).contains(&t.deadline_ns)
                }
            };
            if measured {
                stats.on_cycle_end(&t);
                wake_log.record(&t);
            }
            let past_window = matches!(span, Some(Some((_, until)))
                if t.deadline_ns + (1 + t.missed_deadlines) * BARE_LOOP_PERIOD_NS >= until);
            // Deadlines 0..=t.cycle are done, and the skipped ones after it.
            if t.cycle + 1 + t.missed_deadlines >= deadlines
                || past_window
                || shutdown::requested()
                || stop()
            {
                break;
            }
        }
    }
    BareLoopResult {
        cycles: stats.cycles(),
        deadline_misses: stats.deadline_misses(),
        max_consecutive_misses: stats.max_consecutive_misses(),
        wake_late_us: percentiles_us(stats.wake_late_hist()),
        rt,
        histogram_us: histogram_from_hdr(stats.wake_late_hist()),
        wake_log,
    }
}

// ---------------------------------------------------------------------------
// Histograms in 1 µs buckets (the way cyclictest reports them)
// ---------------------------------------------------------------------------

/// A latency histogram in 1 µs buckets: `[[lower edge µs, count], ..]`,
/// ascending, non-empty buckets only (bucket `b` holds `b ≤ x < b + 1` µs).
pub type HistogramUs = Vec<[u64; 2]>;

/// 1 µs buckets of a ns HDR histogram (each recorded value goes to the
/// bucket of its HDR-equivalent value).
pub fn histogram_from_hdr(h: &Histogram<u64>) -> HistogramUs {
    let mut buckets = std::collections::BTreeMap::<u64, u64>::new();
    for v in h.iter_recorded() {
        *buckets.entry(v.value_iterated_to() / 1000).or_default() += v.count_at_value();
    }
    buckets.into_iter().map(|(b, n)| [b, n]).collect()
}

/// 1 µs buckets of values in µs (negative and NaN go to bucket 0).
pub fn histogram_from_us(values: impl IntoIterator<Item = f64>) -> HistogramUs {
    let mut buckets = std::collections::BTreeMap::<u64, u64>::new();
    for v in values {
        let b = if v.is_finite() && v > 0.0 {
            v.floor() as u64
        } else {
            0
        };
        *buckets.entry(b).or_default() += 1;
    }
    buckets.into_iter().map(|(b, n)| [b, n]).collect()
}

/// min/p50/p99/p99.9/max of a 1 µs histogram (lower bucket edges, as
/// cyclictest's own histogram), `overflow` samples above the last bucket
/// counted at `overflow_at_us`.
pub fn histogram_percentiles(h: &HistogramUs, overflow: u64, overflow_at_us: f64) -> Percentiles {
    let total: u64 = h.iter().map(|b| b[1]).sum::<u64>() + overflow;
    if total == 0 {
        return Percentiles::default();
    }
    let at = |q: f64| {
        let rank = ((q * total as f64).ceil() as u64).clamp(1, total);
        let mut seen = 0;
        for b in h {
            seen += b[1];
            if seen >= rank {
                return b[0] as f64;
            }
        }
        overflow_at_us
    };
    Percentiles {
        min: h.first().map_or(overflow_at_us, |b| b[0] as f64),
        p50: at(0.5),
        p99: at(0.99),
        p999: at(0.999),
        max: if overflow > 0 {
            overflow_at_us
        } else {
            h.last().map_or(0.0, |b| b[0] as f64)
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_floor_beside_the_rig_is_released_clear_of_the_rigs_loops() {
        let ms = rig_run::orchestrate::START_GRID_NS;
        for now in [5 * ms, 5 * ms + 1, 5 * ms + 999_999, 7 * ms + 123_456] {
            let first = first_release(now, Some(BESIDE_PHASE_NS));
            assert_eq!(first % ms, BESIDE_PHASE_NS, "{now}");
            assert!(
                first > now + BARE_LOOP_PERIOD_NS && first <= now + BARE_LOOP_PERIOD_NS + 2 * ms
            );
            // The rig's default phases: plant 0, ECU 300 µs, actuator 600 µs.
            for rig in [0, 300_000, 600_000, ms] {
                assert!((first % ms).abs_diff(rig) >= 200_000);
            }
        }
        assert_eq!(first_release(5 * ms + 7, None), 6 * ms + 7);
    }

    /// With a window, only its cycles are measured and the loop ends after
    /// it: here a 150 ms window set ~100 ms into the loop.
    #[test]
    fn the_floor_beside_measures_only_the_runs_window() {
        let window = BesideWindow {
            start_ns: std::sync::Arc::new(std::sync::atomic::AtomicU64::new(0)),
            span_ns: 150_000_000,
        };
        let w = window.clone();
        let setter = std::thread::spawn(move || {
            std::thread::sleep(std::time::Duration::from_millis(100));
            let start =
                (now_ns() + 20_000_000).next_multiple_of(rig_run::orchestrate::START_GRID_NS);
            w.start_ns
                .store(start, std::sync::atomic::Ordering::Release);
            start
        });
        let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let started = std::time::Instant::now();
        let h = bare_loop_beside(30.0, &RtKnobs::default(), stop, Some(window)).unwrap();
        setter.join().unwrap();
        let r = h.join().unwrap();
        assert!(started.elapsed() < std::time::Duration::from_secs(5));
        // 150 releases in the window (a late wake just before it may skip
        // one or two of them, not its to count), none outside it.
        let n = r.cycles + r.deadline_misses;
        assert!((145..=150).contains(&n), "{n}: {r:?}");
        assert_eq!(r.wake_log.len() as u64, r.cycles);
    }
}
