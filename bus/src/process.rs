//! What the three loop processes share, so their `main`s stay thin:
//! command-line arguments, the resolved run spec, the start handshake with
//! the rig, and the realtime loop wrapper (absolute deadlines, statistics,
//! allocation counting, periodic timing reports, overrun policy).

use std::path::PathBuf;
use std::time::{Duration, Instant};

use crate::config::{LockstepWait, TimedProcess, TimingSpec};
use crate::error::ProcessError;
use crate::rt::{self, PeriodicTimer, RtObtained, WakeLog};
use crate::services::{topic, Bus, TopicPublisher, TopicSubscriber};
use hil_core::alloc_count;
use hil_core::error::FieldError;
use hil_core::msg::{Header, ProcessKind, RigControl, TimingReport, Validate};
use hil_core::run_file::{EcuSection, RunFile};

use crate::timing::{LoopStats, OverrunAction};

pub use hil_core::run_mode::RunMode;

/// Arguments every loop process takes.
#[derive(Debug, Clone)]
pub struct ProcessArgs {
    pub instance: String,
    pub session: u64,
    pub mode: RunMode,
    /// The resolved run spec (`run.json`, as written by `rig run` or `rig resolve`).
    pub spec: PathBuf,
}

pub const USAGE: &str = "--instance ID --session N --mode realtime|lockstep --spec RUN.json";

impl ProcessArgs {
    /// Parse `std::env::args()`.
    pub fn parse() -> Result<Self, ProcessError> {
        Self::parse_from(std::env::args().skip(1))
    }

    /// Parse these arguments (without the program name).
    pub fn parse_from(args: impl IntoIterator<Item = String>) -> Result<Self, ProcessError> {
        let mut args = args.into_iter();
        let (mut instance, mut session, mut mode, mut spec) = (None, None, None, None);
        let required = |flag: &str| ProcessError::usage(flag, "required");
        while let Some(a) = args.next() {
            let mut val = |flag: &str| {
                args.next()
                    .ok_or_else(|| ProcessError::usage(flag, "missing value"))
            };
            match a.as_str() {
                "--instance" => instance = Some(val("--instance")?),
                "--session" => {
                    let v = val("--session")?;
                    session = Some(v.parse::<u64>().map_err(|_| {
                        ProcessError::usage("--session", format!("not a number: {v}"))
                    })?);
                }
                "--mode" => {
                    let m: RunMode = val("--mode")?
                        .parse()
                        .map_err(|e| ProcessError::usage("--mode", e))?;
                    if !m.runs_processes() {
                        return Err(ProcessError::usage(
                            "--mode",
                            format!(
                                "{m} runs no processes (a loop process runs in {})",
                                RunMode::names(&RunMode::PROCESS)
                            ),
                        ));
                    }
                    mode = Some(m);
                }
                "--spec" => spec = Some(PathBuf::from(val("--spec")?)),
                "-h" | "--help" => return Err(ProcessError::usage("usage", USAGE)),
                other => {
                    return Err(ProcessError::usage(
                        other,
                        format!("unexpected argument (usage: {USAGE})"),
                    ))
                }
            }
        }
        let instance = instance.ok_or_else(|| required("--instance"))?;
        crate::services::validate_instance_id(&instance)
            .map_err(|e| ProcessError::usage("--instance", e.to_string()))?;
        Ok(ProcessArgs {
            instance,
            session: session.ok_or_else(|| required("--session"))?,
            mode: mode.unwrap_or(RunMode::Realtime),
            spec: spec.ok_or_else(|| required("--spec"))?,
        })
    }

    /// The run spec (`--spec`) through a reader's typed view of it (a
    /// [`hil_core::run_file::RunFile`] with the sections it needs). A key the
    /// view needs but the file lacks, or a value of the wrong type, is bad
    /// input naming the file and the key's path: `run.json: drive: missing`,
    /// `run.json: params.sim.tick_s: invalid type: ...`.
    pub fn load_run<R: serde::de::DeserializeOwned>(&self) -> Result<R, ProcessError> {
        let text = std::fs::read_to_string(&self.spec).map_err(|e| self.spec_error(e))?;
        // Parsed first (syntax errors carry line and column), then typed from
        // the value (type errors carry the key's path, not a position).
        let value: serde_json::Value =
            serde_json::from_str(&text).map_err(|e| self.spec_error(e))?;
        serde_path_to_error::deserialize(value).map_err(|e| {
            let path = e.path().to_string();
            let reason = e.into_inner().to_string();
            // "missing field `x`" names its struct's path: name the key itself.
            let field_error = match reason
                .strip_prefix("missing field `")
                .and_then(|r| r.strip_suffix('`'))
            {
                Some(key) if path == "." => FieldError::new(key, "missing"),
                Some(key) => FieldError::new(format!("{path}.{key}"), "missing"),
                None => FieldError::new(path, reason),
            };
            self.spec_error(field_error)
        })
    }

    /// An error in this process's run spec file (bad input).
    pub fn spec_error(&self, reason: impl std::fmt::Display) -> ProcessError {
        ProcessError::spec(&self.spec, reason)
    }
}

/// Which period a process's task runs at.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TaskPeriod {
    /// Every plant tick (plant, actuator).
    EveryTick,
    /// The ECU period (`controller_params.period_ms`).
    Controller,
}

impl ProcessArgs {
    /// Everything a runner needs from the run spec (`links`, `timing`, the
    /// ECU period) for a task running at `period` on plant ticks of `tick_s`.
    pub fn run_config<D, P, E: EcuSection, A>(
        &self,
        run: RunFile<D, P, E, A, TimingSpec>,
        tick_s: f64,
        period: TaskPeriod,
    ) -> Result<crate::runner::RunConfig, ProcessError> {
        let controller_period_ticks = run
            .ecu_period_ticks(tick_s)
            .map_err(|e| self.spec_error(e))?;
        Ok(crate::runner::RunConfig {
            args: self.clone(),
            links: run.links,
            timing: run.timing,
            tick_s,
            period_ticks: match period {
                TaskPeriod::EveryTick => 1,
                TaskPeriod::Controller => controller_period_ticks,
            },
            controller_period_ticks,
        })
    }

    /// Write this process's [`ProcessStatus`] next to the run spec (atomically:
    /// a temporary file renamed into place). Called once, after the loop.
    pub fn write_status(
        &self,
        process: &str,
        status: &ProcessStatus,
    ) -> Result<(), crate::files::FileError> {
        let dir = self.spec.parent().unwrap_or(std::path::Path::new("."));
        let path = ProcessStatus::path(dir, process);
        // A struct of strings and numbers: serialising it cannot fail.
        let text = serde_json::to_string_pretty(status).expect("ProcessStatus serialises");
        crate::files::write_atomic(&path, text.as_bytes())
    }

    /// Record what the OS granted next to the run spec (`rt-<process>.json`),
    /// for the rig's summary (requested vs obtained). Called once, before the loop.
    /// A failure is a warning on stderr: the run goes on without the record.
    pub fn write_rt_obtained(&self, process: &str, obtained: &RtObtained) {
        let dir = self.spec.parent().unwrap_or(std::path::Path::new("."));
        let path = dir.join(format!("rt-{process}.json"));
        let text = serde_json::to_string_pretty(obtained).expect("RtObtained serialises");
        if let Err(e) = crate::files::write_atomic(&path, text.as_bytes()) {
            eprintln!("{process}: warning: {e}");
        }
    }
}

/// How a loop process exits; the rig maps these codes to a run outcome
/// (documented in ARCHITECTURE.md).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(i32)]
pub enum ExitCode {
    /// The scenario ended or the rig stopped the run.
    Ok = 0,
    /// Something failed at run time (bus, peers, files).
    Failure = 1,
    /// Bad arguments or run spec; nothing ran.
    BadInput = 2,
    /// The overrun policy halted the run.
    OverrunHalt = 3,
}

/// How a loop process ended, as written to its status file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ProcessOutcome {
    Done,
    OverrunHalt,
    Failed,
}

/// `status-<process>.json`, written next to the run spec when a loop process
/// ends: the process ↔ rig protocol for halts and warnings (the rig does not
/// read the processes' logs).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ProcessStatus {
    pub outcome: ProcessOutcome,
    /// One line: why it halted or failed (empty when done).
    pub detail: String,
    /// Things the rig should know, e.g. a peer that stopped answering.
    pub warnings: Vec<String>,
    /// Messages this process sent per data topic (its own count; the rig's
    /// `summary.trace.topics.<topic>.sent`). Timing reports are not in it.
    #[serde(default)]
    pub sent: std::collections::BTreeMap<String, u64>,
}

impl ProcessStatus {
    /// The status file of `process` (`plant`, `actuator`, `controller`) in a run folder.
    pub fn path(run_dir: &std::path::Path, process: &str) -> PathBuf {
        run_dir.join(format!("status-{process}.json"))
    }
    /// Read a process's status; `Ok(None)` when it wrote none (it was killed).
    pub fn read(
        run_dir: &std::path::Path,
        process: &str,
    ) -> Result<Option<Self>, crate::files::ReadError> {
        let path = Self::path(run_dir, process);
        match std::fs::read_to_string(&path) {
            Ok(text) => serde_json::from_str(&text)
                .map(Some)
                .map_err(|e| crate::files::ReadError::parse(&path, e)),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
            Err(e) => Err(crate::files::ReadError::io(&path, e)),
        }
    }
}

/// Print one line and exit: 2 for bad input, 1 for a failure.
pub fn exit_with(process: &str, code: i32, msg: &str) -> ! {
    eprintln!("{process}: {msg}");
    std::process::exit(code)
}

/// Print the error on one line and exit with its code (2 for bad input).
pub fn exit_on(process: &str, e: &ProcessError) -> ! {
    let code = if e.is_bad_input() {
        ExitCode::BadInput
    } else {
        ExitCode::Failure
    };
    exit_with(process, code as i32, &e.to_string())
}

/// Watches `rig/control` for the start time and the stop request.
pub struct Control {
    sub: TopicSubscriber<RigControl>,
    session: u64,
    start_mono_ns: Option<u64>,
    stop: bool,
    pub rejected: u64,
}

impl Control {
    pub fn new(bus: &Bus, session: u64) -> Result<Self, ProcessError> {
        let sub = bus.subscriber::<topic::RigControl>()?;
        Ok(Control {
            sub,
            session,
            start_mono_ns: None,
            stop: false,
            rejected: 0,
        })
    }

    /// Drain control messages. Real-time safe (receive does not allocate).
    pub fn poll(&mut self) {
        loop {
            let sample = match self.sub.receive() {
                Ok(Some(s)) => s,
                Ok(None) => break,
                // Counted with the rejected control messages (the loop's
                // `rejected_messages`); the next poll tries again.
                Err(_) => {
                    self.rejected += 1;
                    break;
                }
            };
            let c = *sample.payload();
            if c.validate(self.session).is_err() {
                self.rejected += 1;
                continue;
            }
            if c.start_mono_ns > 0 {
                self.start_mono_ns = Some(c.start_mono_ns);
            }
            if c.stop == 1 {
                self.stop = true;
            }
        }
    }

    /// Wait (polling every 1 ms) for the rig's start time.
    pub fn wait_for_start(&mut self, timeout: Duration) -> Result<u64, ProcessError> {
        let t0 = Instant::now();
        loop {
            self.poll();
            if let Some(s) = self.start_mono_ns {
                return Ok(s);
            }
            if self.stop || crate::shutdown::requested() {
                return Err(ProcessError::StoppedBeforeStart);
            }
            if t0.elapsed() > timeout {
                return Err(ProcessError::NoStart(timeout.as_secs_f64()));
            }
            std::thread::sleep(Duration::from_millis(1));
        }
    }

    pub fn stop_requested(&self) -> bool {
        self.stop || crate::shutdown::requested()
    }
}

/// The realtime loop of one process: absolute deadlines from the rig's start
/// time, statistics, allocation counting and periodic timing reports.
pub struct RtLoop {
    timer: PeriodicTimer,
    stats: LoopStats,
    kind: ProcessKind,
    session: u64,
    report_pub: TopicPublisher<TimingReport>,
    report_every: u64,
    allocs_before: u64,
    last_missed: bool,
    /// Timing reports sent so far (the next report's `header.seq`).
    reports_sent: u64,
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
        kind: ProcessKind,
        session: u64,
        start_ns: u64,
        period_ns: u64,
        timing: &TimingSpec,
    ) -> Result<Self, ProcessError> {
        let report_pub = bus.publisher::<topic::TimingReport>()?;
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
            kind,
            session,
            report_pub,
            report_every: (1_000_000_000 / period_ns).max(1),
            allocs_before: 0,
            last_missed: false,
            reports_sent: 0,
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
            self.wake_log_path = args
                .spec
                .parent()
                .map(|d| d.join(format!("wake-{process}.json")));
        }
    }

    /// Publish a timing report (the iceoryx2 send's own allocation is
    /// excluded: it is inside iceoryx2 0.10, see bus::alloc_count).
    pub fn publish_report(&mut self, mut header: Header, is_final: bool) {
        header.session_id = self.session;
        header.sent_ns = rt::now_ns();
        header.seq = self.reports_sent as u32;
        let r = self.stats.report(header, self.kind, is_final);
        // A failed report is not counted as sent (no gap in `seq`); the
        // cycle counters still go out in the next one.
        if alloc_count::excluded(|| self.report_pub.send_copy(r)).is_ok() {
            self.reports_sent += 1;
        }
    }
}

impl Drop for RtLoop {
    fn drop(&mut self) {
        if let Some(path) = self.wake_log_path.take() {
            let doc = serde_json::json!({
                "period_ns": self.timer.period_ns(),
                "phase_ns": self.timer.phase_ns(),
                "log": &self.wake_log,
            });
            // After the loop: the run is over, a lost wake log is a warning.
            if let Err(e) = crate::files::write_atomic(&path, doc.to_string().as_bytes()) {
                eprintln!("{}: warning: {e}", self.kind.name());
            }
        }
    }
}

/// Lockstep statistics: per-tick execution cost, no deadlines.
pub struct LockstepStats {
    pub stats: LoopStats,
    kind: ProcessKind,
    session: u64,
    report_pub: TopicPublisher<TimingReport>,
    t0: u64,
    allocs_before: u64,
    /// Timing reports sent so far (the next report's `header.seq`).
    reports_sent: u64,
}

impl LockstepStats {
    pub fn new(
        bus: &Bus,
        kind: ProcessKind,
        session: u64,
        period_ns: u64,
    ) -> Result<Self, ProcessError> {
        Ok(LockstepStats {
            stats: LoopStats::new(period_ns),
            kind,
            session,
            report_pub: bus.publisher::<topic::TimingReport>()?,
            t0: 0,
            allocs_before: 0,
            reports_sent: 0,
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
    pub fn publish_report(&mut self, mut header: Header, is_final: bool) {
        header.session_id = self.session;
        header.sent_ns = rt::now_ns();
        header.seq = self.reports_sent as u32;
        let r = self.stats.report(header, self.kind, is_final);
        // A failed report is not counted as sent (no gap in `seq`); the
        // cycle counters still go out in the next one.
        if alloc_count::excluded(|| self.report_pub.send_copy(r)).is_ok() {
            self.reports_sent += 1;
        }
    }
}

/// One wait of a lockstep process for events on `listener`, by the chosen
/// strategy ([`LockstepWait`]). `on_event` sees every pending event id once
/// (events coalesce). Returns after events arrived or after a slice of
/// waiting (event: blocks up to 50 ms; spin: polls without blocking for up to
/// ~1 ms, spinning briefly and then yielding the CPU between polls, so the
/// processes it waits for can run on the same core). The caller loops,
/// checking stop/timeout between slices. Real-time safe (no allocation).
pub fn lockstep_wait_slice(
    listener: &crate::services::EventListener,
    wait: LockstepWait,
    mut on_event: impl FnMut(iceoryx2::prelude::EventId) -> bool,
) -> bool {
    match wait {
        LockstepWait::Event => {
            let mut done = false;
            let _ = listener.timed_wait(|a| done |= on_event(a.id), Duration::from_millis(50));
            done
        }
        LockstepWait::Spin => {
            let t0 = rt::now_ns();
            let mut polls = 0u32;
            loop {
                let mut done = false;
                let _ = listener.try_wait(|a| done |= on_event(a.id));
                if done {
                    return true;
                }
                polls = polls.wrapping_add(1);
                if polls <= SPIN_POLLS_BEFORE_YIELD {
                    std::hint::spin_loop();
                } else {
                    // SAFETY: plain syscall; gives the core to another runnable task.
                    unsafe { libc::sched_yield() };
                    if polls.is_multiple_of(64) && rt::now_ns() - t0 > 1_000_000 {
                        return false;
                    }
                }
            }
        }
    }
}

/// Spin lockstep: polls before each poll is followed by a `sched_yield`. A
/// peer on the other core answers within a few µs, so a short spin catches
/// it without a syscall; beyond that, yielding lets a peer on the same core run.
const SPIN_POLLS_BEFORE_YIELD: u32 = 32;

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(args: &[&str]) -> Result<ProcessArgs, ProcessError> {
        ProcessArgs::parse_from(args.iter().map(|s| s.to_string()))
    }

    fn usage_flag(e: ProcessError) -> String {
        match e {
            ProcessError::Usage { flag, .. } => flag,
            other => panic!("not a usage error: {other}"),
        }
    }

    #[test]
    fn arguments_parse_and_errors_name_the_flag() {
        let a = parse(&[
            "--instance",
            "r1",
            "--session",
            "7",
            "--spec",
            "/x/run.json",
        ])
        .unwrap();
        assert_eq!((a.instance.as_str(), a.session), ("r1", 7));
        assert_eq!(a.mode, RunMode::Realtime, "realtime by default");
        assert_eq!(usage_flag(parse(&[]).unwrap_err()), "--instance");
        assert_eq!(
            usage_flag(parse(&["--instance", "r1", "--spec", "s"]).unwrap_err()),
            "--session"
        );
        let e = parse(&["--instance", "r1", "--session", "one"]).unwrap_err();
        assert_eq!(e.to_string(), "--session: not a number: one");
        assert!(e.is_bad_input());
        assert_eq!(
            usage_flag(parse(&["--mode", "fast"]).unwrap_err()),
            "--mode"
        );
        let e = parse(&["--mode", "inprocess"]).unwrap_err();
        assert_eq!(
            e.to_string(),
            "--mode: inprocess runs no processes (a loop process runs in realtime or lockstep)"
        );
        let a = parse(&[
            "--instance",
            "r1",
            "--session",
            "1",
            "--mode",
            "lockstep",
            "--spec",
            "s",
        ]);
        assert_eq!(a.unwrap().mode, RunMode::Lockstep);
        assert_eq!(usage_flag(parse(&["--session"]).unwrap_err()), "--session");
        assert_eq!(usage_flag(parse(&["--bogus"]).unwrap_err()), "--bogus");
        assert_eq!(
            usage_flag(parse(&["--instance", "not an id"]).unwrap_err()),
            "--instance"
        );
    }

    #[test]
    fn spec_errors_name_the_file_and_the_key() {
        let a = parse(&[
            "--instance",
            "r1",
            "--session",
            "1",
            "--spec",
            "/no/run.json",
        ])
        .unwrap();
        let e = a.load_run::<serde_json::Value>().unwrap_err();
        assert!(e.is_bad_input());
        assert!(e.to_string().starts_with("/no/run.json: "), "{e}");
        #[derive(Debug, serde::Deserialize)]
        #[allow(dead_code)]
        struct View {
            drive: u64,
            params: Sim,
        }
        #[derive(Debug, serde::Deserialize)]
        #[allow(dead_code)]
        struct Sim {
            sim: Tick,
        }
        #[derive(Debug, serde::Deserialize)]
        #[allow(dead_code)]
        struct Tick {
            tick_s: f64,
        }
        let dir = std::env::temp_dir().join(format!("hil-bus-spec-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("run.json");
        let with = |text: &str| {
            std::fs::write(&path, text).unwrap();
            let mut a = a.clone();
            a.spec = path.clone();
            a.load_run::<View>().unwrap_err().to_string()
        };
        let file = path.display();
        assert_eq!(
            with(r#"{"params": {"sim": {"tick_s": 0.001}}}"#),
            format!("{file}: drive: missing")
        );
        assert_eq!(
            with(r#"{"drive": 1, "params": {"sim": {}}}"#),
            format!("{file}: params.sim.tick_s: missing")
        );
        let e = with(r#"{"drive": 1, "params": {"sim": {"tick_s": "x"}}}"#);
        assert!(
            e.starts_with(&format!("{file}: params.sim.tick_s: invalid type")),
            "{e}"
        );
        assert!(!e.contains('\n'), "one line: {e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
