//! What a loop measures around each step: the realtime loop's absolute
//! deadlines, statistics, allocation counting, periodic timing reports and
//! overrun policy ([`RtLoop`]); lockstep's per-tick cost ([`LockstepStats`]).

use std::path::PathBuf;

use crate::config::{TimedProcess, TimingSpec};
use crate::error::ProcessError;
use crate::process::ProcessArgs;
use crate::rt::{self, PeriodicTimer, RtObtained, WakeLog};
use crate::services::{topic, Bus, TopicPublisher};
use crate::timing::{LoopStats, OverrunAction};
use hil_core::alloc_count;
use hil_core::msg::{Header, TimingReport};
use hil_core::topology::TaskId;

/// The timing reports of one process's loop (`timing/report`), numbered by
/// its own count so the logger sees a lost one as a gap in `seq`.
struct Reports {
    kind: TaskId,
    session: u64,
    publisher: TopicPublisher<TimingReport>,
    /// Reports sent so far (the next report's `header.seq`).
    sent: u64,
}

impl Reports {
    fn new(bus: &Bus, kind: TaskId, session: u64) -> Result<Self, ProcessError> {
        Ok(Reports {
            kind,
            session,
            publisher: bus.publisher::<topic::TimingReport>()?,
            sent: 0,
        })
    }

    /// Publish `stats` as a report stamped with `header` (the iceoryx2
    /// send's own allocation is excluded: it is inside iceoryx2 0.10, see
    /// `hil_core::alloc_count`). Real-time safe.
    fn publish(&mut self, stats: &LoopStats, mut header: Header, is_final: bool) {
        header.session_id = self.session;
        header.sent_ns = rt::now_ns();
        header.seq = self.sent as u32;
        let r = stats.report(header, self.kind, is_final);
        // A failed report is not counted as sent (no gap in `seq`); the
        // cycle counters still go out in the next one.
        if alloc_count::excluded(|| self.publisher.send_copy(r)).is_ok() {
            self.sent += 1;
        }
    }
}

/// The realtime loop of one process: absolute deadlines from the rig's start
/// time, statistics, allocation counting and periodic timing reports.
pub struct RtLoop {
    timer: PeriodicTimer,
    stats: LoopStats,
    reports: Reports,
    report_every: u64,
    allocs_before: u64,
    last_missed: bool,
    pub obtained: RtObtained,
    /// Per-cycle lateness (`[timing] wake_log`); empty otherwise.
    wake_log: WakeLog,
    /// Where the wake log goes when the loop is dropped (see [`RtLoop::record_to`]).
    wake_log_path: Option<PathBuf>,
}

impl RtLoop {
    /// Applies this process's real-time knobs ([`TimingSpec::for_process`]:
    /// its own `[timing.<process>]`, else `[timing]`, else the default
    /// layout) to the calling thread (warnings on stderr); the deadlines are
    /// `start + k·period + phase`.
    pub fn new(
        bus: &Bus,
        kind: TaskId,
        session: u64,
        start_ns: u64,
        period_ns: u64,
        timing: &TimingSpec,
    ) -> Result<Self, ProcessError> {
        let reports = Reports::new(bus, kind, session)?;
        let mine = timing.for_process(TimedProcess::from(kind));
        let wake_log = if timing.wake_log {
            WakeLog::with_capacity(rt::WAKE_LOG_CAPACITY)
        } else {
            WakeLog::default()
        };
        // After the wake log's allocation, so mlockall locks it too.
        let obtained = rt::apply(&mine.knobs);
        for w in &obtained.warnings {
            eprintln!("{}: warning: {w}", kind.name());
        }
        let mut timer = PeriodicTimer::new(start_ns, period_ns);
        timer.set_spin_ns(mine.knobs.spin_ns());
        timer.set_phase_ns(mine.phase_ns());
        Ok(RtLoop {
            wake_log,
            wake_log_path: None,
            timer,
            stats: LoopStats::new(period_ns).with_overrun_policy(
                timing.overrun_for(TimedProcess::from(kind)),
                timing.grace_cycles,
            ),
            reports,
            report_every: (1_000_000_000 / period_ns).max(1),
            allocs_before: 0,
            last_missed: false,
            obtained,
        })
    }

    /// Sleep until the next deadline; returns the cycle index.
    #[inline]
    pub fn begin(&mut self) -> u64 {
        self.timer.wait_next();
        self.allocs_before = alloc_count::thread_allocations();
        self.timer.cycle()
    }

    /// Did the previous cycle miss its deadline (for the trace marker)?
    pub fn last_missed(&self) -> bool {
        self.last_missed
    }

    pub fn stats_mut(&mut self) -> &mut LoopStats {
        &mut self.stats
    }

    /// Close the cycle: count allocations made by our code in it, record the
    /// timing, publish a report about once per second, apply the policy.
    #[inline]
    pub fn end(&mut self, header: Header) -> OverrunAction {
        let allocs = alloc_count::thread_allocations().wrapping_sub(self.allocs_before);
        self.stats.add_cycle_allocations(allocs);
        let action = match self.timer.end_cycle() {
            Some(t) => {
                self.wake_log.record(&t);
                self.last_missed = t.missed();
                self.stats.on_cycle_end(&t)
            }
            None => OverrunAction::Continue,
        };
        if self.stats.cycles().is_multiple_of(self.report_every) {
            self.publish_report(header, false);
        }
        action
    }

    /// Writes what the OS granted (`rt-<process>.json`, as
    /// [`ProcessArgs::write_rt_obtained`]) and, with `[timing] wake_log`,
    /// arranges for the per-cycle wake log to be written to
    /// `wake-<process>.json` next to the run spec when the loop ends (on
    /// every path out of it, since it happens on drop).
    pub fn record_to(&mut self, args: &ProcessArgs, process: &str) {
        args.write_rt_obtained(process, &self.obtained);
        if self.wake_log.cycle.capacity() > 0 {
            self.wake_log_path = args.spec.parent().map(|d| WakeLogFile::path(d, process));
        }
    }

    /// Publish a timing report now (the loop sends one about once a second).
    pub fn publish_report(&mut self, header: Header, is_final: bool) {
        self.reports.publish(&self.stats, header, is_final);
    }
}

impl Drop for RtLoop {
    fn drop(&mut self) {
        if let Some(path) = self.wake_log_path.take() {
            let doc = WakeLogFile {
                period_ns: self.timer.period_ns(),
                phase_ns: self.timer.phase_ns(),
                log: std::mem::take(&mut self.wake_log),
            };
            let text = serde_json::to_string(&doc).expect("a wake log serialises");
            // After the loop: the run is over, a lost wake log is a warning.
            if let Err(e) = crate::files::write_atomic(&path, text.as_bytes()) {
                eprintln!("{}: warning: {e}", self.reports.kind.name());
            }
        }
    }
}

/// `wake-<process>.json` (`[timing] wake_log`): a loop's per-cycle wake-up
/// lateness, read back through this type (`rig bench`'s timelines).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct WakeLogFile {
    /// The loop's period [ns].
    pub period_ns: u64,
    /// Its deadlines' phase after `start + k·period` [ns].
    pub phase_ns: u64,
    pub log: crate::rt::WakeLog,
}

impl WakeLogFile {
    /// `wake-<process>.json` in a run folder.
    pub fn path(run_dir: &std::path::Path, process: &str) -> std::path::PathBuf {
        run_dir.join(format!("wake-{process}.json"))
    }

    /// The file of `process` in `run_dir`: `None` when it wrote none, an
    /// error naming the file when unreadable.
    pub fn read(
        run_dir: &std::path::Path,
        process: &str,
    ) -> Result<Option<WakeLogFile>, crate::files::ReadError> {
        crate::files::read_json_if_present(&Self::path(run_dir, process))
    }
}

/// Lockstep statistics: per-tick execution cost, no deadlines.
pub struct LockstepStats {
    pub stats: LoopStats,
    reports: Reports,
    t0: u64,
    allocs_before: u64,
}

impl LockstepStats {
    pub fn new(
        bus: &Bus,
        kind: TaskId,
        session: u64,
        period_ns: u64,
    ) -> Result<Self, ProcessError> {
        Ok(LockstepStats {
            stats: LoopStats::new(period_ns),
            reports: Reports::new(bus, kind, session)?,
            t0: 0,
            allocs_before: 0,
        })
    }
    #[inline]
    pub fn begin(&mut self) {
        self.t0 = rt::now_ns();
        self.allocs_before = alloc_count::thread_allocations();
    }
    /// Record one tick's cost as its execution time.
    #[inline]
    pub fn end(&mut self, cycle: u64) {
        let allocs = alloc_count::thread_allocations().wrapping_sub(self.allocs_before);
        self.stats.add_cycle_allocations(allocs);
        let end = rt::now_ns();
        let t = rt::CycleTiming {
            cycle,
            deadline_ns: self.t0,
            wake_ns: self.t0,
            end_ns: end,
            missed_deadlines: 0,
        };
        self.stats.on_cycle_end(&t);
    }
    /// Publish a timing report now.
    pub fn publish_report(&mut self, header: Header, is_final: bool) {
        self.reports.publish(&self.stats, header, is_final);
    }
}
