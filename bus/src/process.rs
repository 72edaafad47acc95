//! What the three loop processes share, so their `main`s stay thin:
//! command-line arguments, the resolved run spec, the start handshake with
//! the rig, and the realtime loop wrapper (absolute deadlines, statistics,
//! allocation counting, periodic timing reports, overrun policy).

use std::path::PathBuf;
use std::time::{Duration, Instant};

use crate::alloc_count;
use crate::config::TimingSpec;
use crate::msg::{Header, ProcessKind, RigControl, TimingReport, Validate};
use crate::rt::{self, PeriodicTimer, RtObtained};
use crate::services::{topic, Bus, TopicPublisher, TopicSubscriber};
use crate::timing::{LoopStats, OverrunAction};

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RunMode {
    Realtime,
    Lockstep,
}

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
    /// Parse `std::env::args()`; `Err` carries a one-line message.
    pub fn parse() -> Result<Self, String> {
        let mut args = std::env::args().skip(1);
        let (mut instance, mut session, mut mode, mut spec) = (None, None, None, None);
        while let Some(a) = args.next() {
            let mut val = |name: &str| args.next().ok_or_else(|| format!("{name}: missing value"));
            match a.as_str() {
                "--instance" => instance = Some(val("--instance")?),
                "--session" => {
                    let v = val("--session")?;
                    session = Some(v.parse::<u64>().map_err(|_| format!("--session: not a number: {v}"))?);
                }
                "--mode" => {
                    mode = Some(match val("--mode")?.as_str() {
                        "realtime" => RunMode::Realtime,
                        "lockstep" => RunMode::Lockstep,
                        other => return Err(format!("--mode: expected realtime or lockstep, got {other}")),
                    })
                }
                "--spec" => spec = Some(PathBuf::from(val("--spec")?)),
                "-h" | "--help" => return Err(format!("usage: {USAGE}")),
                other => return Err(format!("unexpected argument {other} (usage: {USAGE})")),
            }
        }
        let instance = instance.ok_or("--instance: required")?;
        crate::services::validate_instance_id(&instance).map_err(|e| format!("--instance: {e}"))?;
        Ok(ProcessArgs {
            instance,
            session: session.ok_or("--session: required")?,
            mode: mode.unwrap_or(RunMode::Realtime),
            spec: spec.ok_or("--spec: required")?,
        })
    }

    /// Read one section of the run spec, e.g. `"params"`.
    pub fn section<T: serde::de::DeserializeOwned>(&self, spec: &serde_json::Value, key: &str) -> Result<T, String> {
        let v = spec.get(key).ok_or_else(|| format!("{}: {key}: missing", self.spec.display()))?;
        serde_json::from_value(v.clone()).map_err(|e| format!("{}: {key}: {e}", self.spec.display()))
    }

    pub fn load_spec(&self) -> Result<serde_json::Value, String> {
        let text = std::fs::read_to_string(&self.spec).map_err(|e| format!("{}: {e}", self.spec.display()))?;
        serde_json::from_str(&text).map_err(|e| format!("{}: {e}", self.spec.display()))
    }
}

impl ProcessArgs {
    /// Record what the OS granted next to the run spec (`rt-<process>.json`),
    /// for the rig's summary (requested vs obtained). Called once, before the loop.
    pub fn write_rt_obtained(&self, process: &str, obtained: &RtObtained) {
        if let Some(dir) = self.spec.parent() {
            if let Ok(text) = serde_json::to_string_pretty(obtained) {
                let _ = std::fs::write(dir.join(format!("rt-{process}.json")), text);
            }
        }
    }
}

/// Print one line and exit: 2 for bad input, 1 for a failure.
pub fn exit_with(process: &str, code: i32, msg: &str) -> ! {
    eprintln!("{process}: {msg}");
    std::process::exit(code)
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
    pub fn new(bus: &Bus, session: u64) -> Result<Self, String> {
        let sub = bus.subscriber::<topic::RigControl>().map_err(|e| e.to_string())?;
        Ok(Control { sub, session, start_mono_ns: None, stop: false, rejected: 0 })
    }

    /// Drain control messages. Real-time safe (receive does not allocate).
    pub fn poll(&mut self) {
        while let Ok(Some(sample)) = self.sub.receive() {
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
    pub fn wait_for_start(&mut self, timeout: Duration) -> Result<u64, String> {
        let t0 = Instant::now();
        loop {
            self.poll();
            if let Some(s) = self.start_mono_ns {
                return Ok(s);
            }
            if self.stop || crate::shutdown::requested() {
                return Err("stopped before start".into());
            }
            if t0.elapsed() > timeout {
                return Err(format!("no start from the rig within {:.0} s", timeout.as_secs_f64()));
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
    pub obtained: RtObtained,
}

impl RtLoop {
    /// Applies the real-time knobs to the calling thread (warnings on stderr).
    pub fn new(bus: &Bus, kind: ProcessKind, session: u64, start_ns: u64, period_ns: u64, timing: &TimingSpec) -> Result<Self, String> {
        let report_pub = bus.publisher::<topic::TimingReport>().map_err(|e| e.to_string())?;
        let knobs = timing.knobs();
        let obtained = rt::apply(&knobs);
        for w in &obtained.warnings {
            eprintln!("{}: warning: {w}", kind.name());
        }
        let mut timer = PeriodicTimer::new(start_ns, period_ns);
        timer.set_spin_ns(knobs.spin_ns());
        Ok(RtLoop {
            timer,
            stats: LoopStats::new(period_ns).with_overrun_policy(timing.overrun, timing.grace_cycles),
            kind,
            session,
            report_pub,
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
    pub fn last_missed(&self) -> bool { self.last_missed }

    pub fn stats_mut(&mut self) -> &mut LoopStats { &mut self.stats }

    /// Close the cycle: count allocations made by our code in it, record the
    /// timing, publish a report about once per second, apply the policy.
    #[inline]
    pub fn end(&mut self, header: Header) -> OverrunAction {
        let allocs = alloc_count::thread_allocations().wrapping_sub(self.allocs_before);
        self.stats.add_cycle_allocations(allocs);
        let action = match self.timer.end_cycle() {
            Some(t) => {
                self.last_missed = t.missed();
                self.stats.on_cycle_end(&t)
            }
            None => OverrunAction::Continue,
        };
        if self.stats.cycles() % self.report_every == 0 {
            self.publish_report(header, false);
        }
        action
    }

    /// Publish a timing report (the iceoryx2 send's own allocation is
    /// excluded: it is inside iceoryx2 0.10, see bus::alloc_count).
    pub fn publish_report(&mut self, mut header: Header, is_final: bool) {
        header.session_id = self.session;
        header.sent_ns = rt::now_ns();
        let r = self.stats.report(header, self.kind, is_final);
        alloc_count::excluded(|| {
            let _ = self.report_pub.send_copy(r);
        });
    }
}

/// Send a payload, keeping iceoryx2's internal per-send allocation out of
/// our per-cycle allocation count (it is counted separately).
#[inline]
pub fn send<T: std::fmt::Debug + Copy + iceoryx2::prelude::ZeroCopySend + 'static>(p: &TopicPublisher<T>, v: T) {
    alloc_count::excluded(|| {
        let _ = p.send_copy(v);
    });
}

/// Lockstep statistics: per-tick execution cost, no deadlines.
pub struct LockstepStats {
    pub stats: LoopStats,
    kind: ProcessKind,
    session: u64,
    report_pub: TopicPublisher<TimingReport>,
    t0: u64,
    allocs_before: u64,
}

impl LockstepStats {
    pub fn new(bus: &Bus, kind: ProcessKind, session: u64, period_ns: u64) -> Result<Self, String> {
        Ok(LockstepStats {
            stats: LoopStats::new(period_ns),
            kind,
            session,
            report_pub: bus.publisher::<topic::TimingReport>().map_err(|e| e.to_string())?,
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
        let t = rt::CycleTiming { cycle, deadline_ns: self.t0, wake_ns: self.t0, end_ns: end, missed_deadlines: 0 };
        self.stats.on_cycle_end(&t);
    }
    pub fn publish_report(&mut self, mut header: Header, is_final: bool) {
        header.session_id = self.session;
        header.sent_ns = rt::now_ns();
        let r = self.stats.report(header, self.kind, is_final);
        alloc_count::excluded(|| {
            let _ = self.report_pub.send_copy(r);
        });
    }
}

/// Lockstep: wait until `listener` delivers the event `tick_event_id(tick)`
/// (other ids are ignored; events coalesce, so everything is drained).
/// Returns false on stop/shutdown or after `timeout`. Real-time safe.
pub fn wait_tick_event(
    listener: &crate::services::EventListener,
    tick: u64,
    timeout: Duration,
    control: &mut Control,
) -> bool {
    let t0 = Instant::now();
    loop {
        let mut got = false;
        let _ = listener.timed_wait(|a| got |= crate::services::is_tick_event(a.id, tick), Duration::from_millis(50));
        if got {
            return true;
        }
        control.poll();
        if control.stop_requested() || t0.elapsed() > timeout {
            return false;
        }
    }
}

/// Lockstep: wait for the next plant tick notification; returns `false` when
/// the plant signalled the end (or stop/shutdown/timeout).
pub fn wait_plant_tick(listener: &crate::services::EventListener, timeout: Duration, control: &mut Control) -> bool {
    let t0 = Instant::now();
    loop {
        let mut tick = false;
        let mut stop = false;
        let _ = listener.timed_wait(
            |a| {
                if a.id.as_value() == crate::services::EVENT_ID_STOP {
                    stop = true;
                } else if a.id.as_value() < crate::services::EVENT_ID_STOP {
                    tick = true;
                }
            },
            Duration::from_millis(50),
        );
        if stop {
            return false;
        }
        if tick {
            return true;
        }
        control.poll();
        if control.stop_requested() || t0.elapsed() > timeout {
            return false;
        }
    }
}
