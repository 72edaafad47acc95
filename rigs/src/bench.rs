//! The measurement parts of `rig bench` (SPEC §10, §12, §13): the OS floor
//! and the raw IPC cost, measured in the same run as the full rig so that the
//! rig's numbers can be reported as ratios to them.
//!
//! - [`bare_loop`]: a cyclictest-like 1 kHz loop on absolute deadlines
//!   ([`PeriodicTimer`], optional spin tail), doing no work: its wake-up
//!   lateness is the floor any 1 kHz loop of the rig can reach here.
//! - [`ipc_roundtrip`]: ping-pong of a [`Sensors`] payload (the real 1 kHz
//!   message size) between this process and a child process over an
//!   iceoryx2 publish-subscribe pair, either event-driven (notify + blocking
//!   listener wait, as the lockstep handshake does) or busy-polling.
//!   The child side is [`pong_main`] (hidden subcommand
//!   `rig __bench-pong --instance ID --mode event|spin`).
//! - [`BenchReport`] / [`render_table`]: the `rig bench --json` shape and the
//!   side-by-side table with the ratios.
//! - [`spawn_cpu_load`]: busy threads for `--load N`.
//!
//! All wall-clock numbers are in µs, from HDR histograms (3 significant
//! digits). Nothing here asserts speed: on a shared 2-core VM only ratios
//! measured in the same run mean anything.

use std::fmt::Write as _;
use std::path::Path;
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

use anyhow::{anyhow, bail, Context as _};
use hdrhistogram::Histogram;
use hil_bus::msg::{Header, Percentiles, Sensors};
use hil_bus::rt::{self, now_ns, PeriodicTimer, RtKnobs, RtObtained};
use hil_bus::services::{
    self, cleanup_stale, instance_config, wait_for_listeners, wait_for_subscribers, Bus, EventSpec, Topic, TopicSpec,
};
use hil_bus::shutdown;
use hil_bus::timing::{percentiles_us, LoopStats, HIST_MAX_NS};
use iceoryx2::port::update_connections::UpdateConnections as _;
use iceoryx2::prelude::PortFactory as _;
use serde::{Deserialize, Serialize};

// ---------------------------------------------------------------------------
// Bare loop (the OS floor)
// ---------------------------------------------------------------------------

/// Period of the bare loop: 1 kHz, like the plant and actuator loops [ns].
pub const BARE_LOOP_PERIOD_NS: u64 = services::PLANT_PERIOD_NS;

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
        Ok(handle) => handle.join().unwrap_or_else(|panic| std::panic::resume_unwind(panic)),
        // Could not start a thread (resource limits): measure on this one.
        Err(_) => run_bare_loop(deadlines, knobs),
    }
}

fn seconds_to_cycles(seconds: f64) -> u64 {
    if seconds.is_finite() && seconds > 0.0 {
        (seconds * 1e9 / BARE_LOOP_PERIOD_NS as f64).round() as u64
    } else {
        0
    }
}

fn run_bare_loop(deadlines: u64, knobs: &RtKnobs) -> BareLoopResult {
    let rt = rt::apply(knobs);
    let mut stats = LoopStats::new(BARE_LOOP_PERIOD_NS);
    if deadlines > 0 {
        // First deadline one period ahead: the set-up above is not measured.
        let mut timer = PeriodicTimer::new(now_ns() + BARE_LOOP_PERIOD_NS, BARE_LOOP_PERIOD_NS);
        timer.set_spin_ns(knobs.spin_ns());
        loop {
            timer.wait_next();
            let Some(mut t) = timer.end_cycle() else { break };
            // Releases skipped past the end of the span are not this loop's
            // misses (a very late last wake would otherwise overshoot).
            t.missed_deadlines = t.missed_deadlines.min(deadlines - (t.cycle + 1));
            stats.on_cycle_end(&t);
            // Deadlines 0..=t.cycle are done, and the skipped ones after it.
            if t.cycle + 1 + t.missed_deadlines >= deadlines || shutdown::requested() {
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
    }
}

// ---------------------------------------------------------------------------
// IPC round trip
// ---------------------------------------------------------------------------

/// How the two sides of [`ipc_roundtrip`] wait for each other.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RoundTripMode {
    /// Each side publishes, then `notify()`s an event service; the other side
    /// sleeps in `listener.timed_wait` (no spinning) and then receives. The
    /// mechanism of the lockstep handshake.
    Event,
    /// Each side busy-polls `subscriber.receive()`. Costs a whole core per side.
    Spin,
}

impl RoundTripMode {
    pub fn as_str(self) -> &'static str {
        match self {
            RoundTripMode::Event => "event",
            RoundTripMode::Spin => "spin",
        }
    }
}

impl std::fmt::Display for RoundTripMode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

impl std::str::FromStr for RoundTripMode {
    type Err = String;
    /// `"event"` or `"spin"` (case-insensitive).
    fn from_str(s: &str) -> Result<Self, String> {
        match s.trim().to_ascii_lowercase().as_str() {
            "event" => Ok(RoundTripMode::Event),
            "spin" => Ok(RoundTripMode::Spin),
            _ => Err(format!("round-trip mode \"{s}\": expected \"event\" or \"spin\"")),
        }
    }
}

/// How much [`ipc_roundtrip`] measures (after the warm-up).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RoundTrips {
    /// As many round trips as fit in this many seconds.
    Seconds(f64),
    /// Exactly this many round trips.
    Count(u64),
}

/// Round trips done before measuring (connections settle, caches and page
/// tables warm up); not recorded.
pub const IPC_WARMUP_ROUND_TRIPS: u64 = 500;

/// Name of the hidden `rig` subcommand that runs [`pong_main`].
pub const PONG_SUBCOMMAND: &str = "__bench-pong";

/// The pong child gives up when it has heard nothing from the parent (no
/// connection, no ping) for this long; see [`pong_main`].
pub const PONG_IDLE_TIMEOUT: Duration = Duration::from_secs(10);

/// How long the parent waits for the pong child to connect.
const CONNECT_TIMEOUT: Duration = Duration::from_secs(10);
/// A single round trip taking longer than this is an error (the peer hangs).
const ROUND_TRIP_TIMEOUT_NS: u64 = 5_000_000_000;
/// Granularity of the blocking waits; between them liveness is checked.
const WAIT_SLICE: Duration = Duration::from_millis(100);
/// How long the parent waits for the child to exit after "stop" before killing it.
const STOP_GRACE: Duration = Duration::from_secs(2);

/// `header.tick` of the stop message (the parent is done; the child exits 0).
const STOP_TICK: u64 = u64::MAX;

/// `bench/ping`: parent → pong child.
struct PingTopic;
impl Topic for PingTopic {
    type Payload = Sensors;
    const SPEC: TopicSpec = bench_topic("bench/ping");
}
/// `bench/pong`: pong child → parent (the echo).
struct PongTopic;
impl Topic for PongTopic {
    type Payload = Sensors;
    const SPEC: TopicSpec = bench_topic("bench/pong");
}

/// One sample in flight at a time; history 0, so a late subscriber never sees
/// an old ping. Room for a not-yet-cleaned dead peer.
const fn bench_topic(name: &'static str) -> TopicSpec {
    TopicSpec { name, history_size: 0, subscriber_max_buffer_size: 16, max_publishers: 2, max_subscribers: 2, max_nodes: 8 }
}

/// Event services of the same names (allowed by iceoryx2), for [`RoundTripMode::Event`].
const PING_EVENT: EventSpec = EventSpec { name: "bench/ping", max_notifiers: 2, max_listeners: 2, max_nodes: 8 };
const PONG_EVENT: EventSpec = EventSpec { name: "bench/pong", max_notifiers: 2, max_listeners: 2, max_nodes: 8 };

/// Result of [`ipc_roundtrip`]; all latencies in µs.
///
/// ```json
/// {"mode":"event","round_trips":20000,"warmup":500,"mean":62.1,
///  "min":..,"p50":..,"p99":..,"p999":..,"max":..}
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RoundTripResult {
    pub mode: RoundTripMode,
    /// Round trips measured (after the warm-up).
    pub round_trips: u64,
    /// Round trips done before measuring.
    pub warmup: u64,
    /// Exact mean round-trip time [µs] (not from the histogram).
    pub mean: f64,
    /// min/p50/p99/p99.9/max round-trip time [µs].
    #[serde(flatten)]
    pub latency: Percentiles,
    /// Samples received that did not answer the ping in flight (another
    /// session's or an older tick's); ignored. 0 normally.
    #[serde(default)]
    pub stray_samples: u64,
    /// Process id the pong child had (it has been reaped when this is returned).
    #[serde(skip)]
    pub pong_pid: u32,
    /// How the pong child ended: its exit code, or `None` if it was killed
    /// (by us, after the stop grace) or died by a signal.
    #[serde(skip)]
    pub pong_exit_code: Option<i32>,
}

/// The default pong command: `pong_exe __bench-pong --instance ID --mode M`.
/// `pong_exe` is normally the `rig` binary itself (`std::env::current_exe()`).
pub fn pong_command(pong_exe: &Path, instance_id: &str, mode: RoundTripMode) -> Command {
    let mut cmd = Command::new(pong_exe);
    cmd.args([PONG_SUBCOMMAND, "--instance", instance_id, "--mode", mode.as_str()]);
    cmd
}

/// Measures the iceoryx2 round trip between this process and a pong child
/// started as `pong_exe __bench-pong --instance ID --mode M` (see
/// [`pong_command`], [`ipc_roundtrip_with`]).
pub fn ipc_roundtrip(amount: RoundTrips, mode: RoundTripMode, pong_exe: &Path, instance_id: &str) -> anyhow::Result<RoundTripResult> {
    ipc_roundtrip_with(amount, mode, instance_id, pong_command(pong_exe, instance_id, mode))
}

/// Measures the iceoryx2 round trip with any command that ends up calling
/// [`pong_main`]`(instance_id, mode)` (tests start their own binary).
///
/// Sequence: clean stale resources of the instance; create this side's ports
/// (`bench/ping` publisher, `bench/pong` subscriber, and in event mode the
/// `bench/ping` notifier and `bench/pong` listener); start the child (stdout
/// discarded, stderr inherited; it gets SIGKILL if this thread dies, via
/// `PR_SET_PDEATHSIG`); wait until its ports are connected; do
/// [`IPC_WARMUP_ROUND_TRIPS`] unmeasured round trips; measure; send "stop";
/// reap the child (killing it if it has not exited after 2 s).
///
/// One round trip = publish a `Sensors` sample (tick = sequence number) [+
/// notify], then wait for the child's echo of that tick; timed from before
/// the publish to after the echo is received. In event mode nothing spins:
/// the waits are `listener.timed_wait` in 100 ms slices.
///
/// Errors: the child cannot be started, does not connect within 10 s, exits,
/// or leaves a round trip unanswered for 5 s; or a shutdown was requested
/// (Ctrl-C). The child is reaped on every path.
pub fn ipc_roundtrip_with(amount: RoundTrips, mode: RoundTripMode, instance_id: &str, pong: Command) -> anyhow::Result<RoundTripResult> {
    if let RoundTrips::Seconds(s) = amount {
        if !(s.is_finite() && s >= 0.0) {
            bail!("ipc round trip: seconds must be a non-negative number, got {s}");
        }
    }
    let cfg = instance_config(instance_id)?;
    cleanup_stale(&cfg).context("cleaning stale bench resources")?;
    let bus = Bus::open(instance_id, "bench-ping")?;
    let ping_pub = bus.publisher::<PingTopic>()?;
    let pong_sub = bus.subscriber::<PongTopic>()?;
    let ping_topic = bus.topic::<PingTopic>()?;
    let pong_topic = bus.topic::<PongTopic>()?;
    let (ping_event, pong_event) = (bus.event(&PING_EVENT)?, bus.event(&PONG_EVENT)?);
    let event_ports = match mode {
        RoundTripMode::Event => Some((bus.notifier(&PING_EVENT)?, bus.listener(&PONG_EVENT)?)),
        RoundTripMode::Spin => None,
    };

    let mut child = PongChild::spawn(pong).context("starting the bench pong process")?;

    // Wait until the child's ports are there, failing fast if it exits.
    let t_connect = std::time::Instant::now();
    loop {
        let connected = wait_for_subscribers(&ping_topic, 1, Duration::ZERO)
            && pong_topic.dynamic_config().number_of_publishers() >= 1
            && (mode == RoundTripMode::Spin
                || (wait_for_listeners(&ping_event, 1, Duration::ZERO) && pong_event.dynamic_config().number_of_notifiers() >= 1));
        if connected {
            break;
        }
        child.check_alive()?;
        if t_connect.elapsed() > CONNECT_TIMEOUT {
            bail!("bench pong process did not connect within {} s", CONNECT_TIMEOUT.as_secs());
        }
        if shutdown::requested() {
            bail!("interrupted");
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    // Make sure the child's subscriber is connected before the first sample.
    ping_pub.update_connections().map_err(|e| anyhow!("bench/ping: update_connections: {e:?}"))?;

    // A session id of our own, so echoes of anything else are recognised.
    let session_id = (u64::from(std::process::id()) << 32) ^ (now_ns() & 0xffff_ffff) | 1;
    let mut hist = Histogram::<u64>::new_with_bounds(1, HIST_MAX_NS, 3).expect("valid histogram bounds");
    let mut sum_ns: u128 = 0;
    let mut stray = 0u64;
    let mut tick = 0u64;

    let one = |tick: u64, stray: &mut u64, child: &mut PongChild| -> anyhow::Result<u64> {
        let ping = Sensors { header: Header { session_id, tick, sent_ns: now_ns(), ..Default::default() }, ..Default::default() };
        let t0 = now_ns();
        ping_pub.send_copy(ping).map_err(|e| anyhow!("bench/ping: send: {e:?}"))?;
        if let Some((notifier, _)) = &event_ports {
            notifier.notify().map_err(|e| anyhow!("bench/ping: notify: {e:?}"))?;
        }
        let mut polls = 0u32;
        loop {
            match pong_sub.receive().map_err(|e| anyhow!("bench/pong: receive: {e:?}"))? {
                Some(s) => {
                    let h = s.payload().header;
                    if h.session_id == session_id && h.tick == tick {
                        return Ok(now_ns() - t0);
                    }
                    *stray += 1;
                    continue;
                }
                None => {}
            }
            let check = match &event_ports {
                Some((_, listener)) => {
                    let n = listener.timed_wait(|_| {}, WAIT_SLICE).map_err(|e| anyhow!("bench/pong: wait: {e:?}"))?;
                    n == 0 // a wait slice passed without any notification
                }
                None => {
                    std::hint::spin_loop();
                    polls = polls.wrapping_add(1);
                    polls % 65_536 == 0
                }
            };
            if check {
                let waited = now_ns() - t0;
                if waited > WAIT_SLICE.as_nanos() as u64 {
                    child.check_alive()?;
                }
                if waited > ROUND_TRIP_TIMEOUT_NS {
                    bail!("bench pong process did not answer round trip {tick} within {} s", ROUND_TRIP_TIMEOUT_NS / 1_000_000_000);
                }
                if shutdown::requested() {
                    bail!("interrupted");
                }
            }
        }
    };

    let run = (|| -> anyhow::Result<()> {
        for _ in 0..IPC_WARMUP_ROUND_TRIPS {
            one(tick, &mut stray, &mut child)?;
            tick += 1;
        }
        let t_start = now_ns();
        let mut measured = 0u64;
        loop {
            let done = match amount {
                RoundTrips::Count(n) => measured >= n,
                RoundTrips::Seconds(s) => (now_ns() - t_start) as f64 >= s * 1e9,
            };
            if done {
                break;
            }
            if shutdown::requested() {
                bail!("interrupted");
            }
            let ns = one(tick, &mut stray, &mut child)?;
            tick += 1;
            measured += 1;
            sum_ns += u128::from(ns);
            hist.saturating_record(ns.max(1));
        }
        Ok(())
    })();

    // Stop the child on every path, then reap it.
    let stop = Sensors { header: Header { session_id, tick: STOP_TICK, ..Default::default() }, ..Default::default() };
    let _ = ping_pub.send_copy(stop);
    if let Some((notifier, _)) = &event_ports {
        let _ = notifier.notify();
    }
    let pong_pid = child.pid();
    let status = child.finish(STOP_GRACE);
    run?;
    let status = status.context("reaping the bench pong process")?;
    let n = hist.len();
    Ok(RoundTripResult {
        mode,
        round_trips: n,
        warmup: IPC_WARMUP_ROUND_TRIPS,
        mean: if n == 0 { 0.0 } else { sum_ns as f64 / n as f64 / 1000.0 },
        latency: percentiles_us(&hist),
        stray_samples: stray,
        pong_pid,
        pong_exit_code: status.code(),
    })
}

/// The pong child: reaped (and killed first if still running) when dropped.
struct PongChild {
    child: Option<Child>,
    pid: u32,
}

impl PongChild {
    fn spawn(mut cmd: Command) -> std::io::Result<Self> {
        use std::os::unix::process::CommandExt as _;
        cmd.stdin(Stdio::null()).stdout(Stdio::null()); // stderr as the caller set it (default: inherited)
        // SAFETY: getpid is async-signal-safe.
        let parent = unsafe { libc::getpid() };
        // SAFETY: the closure runs between fork and exec and calls only
        // async-signal-safe functions (prctl, getppid, _exit).
        unsafe {
            cmd.pre_exec(move || {
                // Die with the thread that started us...
                if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL as libc::c_ulong, 0, 0, 0) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
                // ...also if it died before the prctl above.
                if libc::getppid() != parent {
                    libc::_exit(1);
                }
                Ok(())
            });
        }
        let child = cmd.spawn()?;
        let pid = child.id();
        Ok(Self { child: Some(child), pid })
    }

    fn pid(&self) -> u32 {
        self.pid
    }

    /// Error if the child has already exited (it is reaped by `try_wait`).
    fn check_alive(&mut self) -> anyhow::Result<()> {
        if let Some(c) = self.child.as_mut() {
            if let Some(status) = c.try_wait().context("checking the bench pong process")? {
                bail!("bench pong process exited early ({status})");
            }
        }
        Ok(())
    }

    /// Waits up to `grace` for the child to exit, then kills it; always reaps.
    fn finish(mut self, grace: Duration) -> std::io::Result<ExitStatus> {
        let mut c = self.child.take().expect("child present until finish");
        let t0 = std::time::Instant::now();
        loop {
            if let Some(status) = c.try_wait()? {
                return Ok(status);
            }
            if t0.elapsed() >= grace {
                let _ = c.kill();
                return c.wait();
            }
            std::thread::sleep(Duration::from_millis(2));
        }
    }
}

impl Drop for PongChild {
    fn drop(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// The child side of [`ipc_roundtrip`], run by `rig __bench-pong --instance
/// ID --mode event|spin`: echoes every `bench/ping` sample on `bench/pong`
/// (in event mode: woken by the `bench/ping` event, and notifying
/// `bench/pong` after each echo) until the stop message.
///
/// Exits `Ok` on the stop message or on SIGINT/SIGTERM (installs
/// [`hil_bus::shutdown`]); with an error when its parent dies (its parent
/// pid changes; the parent also arranges SIGKILL via `PR_SET_PDEATHSIG`),
/// when nothing connects or no ping arrives for [`PONG_IDLE_TIMEOUT`], or on
/// an iceoryx2 failure.
pub fn pong_main(instance_id: &str, mode: RoundTripMode) -> anyhow::Result<()> {
    pong_main_with(instance_id, mode, PONG_IDLE_TIMEOUT)
}

/// [`pong_main`] with another idle timeout (tests).
pub fn pong_main_with(instance_id: &str, mode: RoundTripMode, idle_timeout: Duration) -> anyhow::Result<()> {
    shutdown::install().context("installing the signal handler")?;
    // SAFETY: plain syscall.
    let parent = unsafe { libc::getppid() };
    let parent_gone = || unsafe { libc::getppid() } != parent;
    let cfg = instance_config(instance_id)?;
    cleanup_stale(&cfg).context("cleaning stale bench resources")?;
    let bus = Bus::open(instance_id, "bench-pong")?;
    let ping_sub = bus.subscriber::<PingTopic>()?;
    let pong_pub = bus.publisher::<PongTopic>()?;
    let pong_topic = bus.topic::<PongTopic>()?;
    let event_ports = match mode {
        RoundTripMode::Event => Some((bus.listener(&PING_EVENT)?, bus.notifier(&PONG_EVENT)?, bus.event(&PONG_EVENT)?)),
        RoundTripMode::Spin => None,
    };

    // Wait for the parent's ports (they exist before we are started).
    let t0 = std::time::Instant::now();
    loop {
        let connected = wait_for_subscribers(&pong_topic, 1, Duration::ZERO)
            && event_ports.as_ref().is_none_or(|(_, _, svc)| wait_for_listeners(svc, 1, Duration::ZERO));
        if connected {
            break;
        }
        if parent_gone() {
            bail!("bench pong: parent process is gone");
        }
        if shutdown::requested() {
            return Ok(());
        }
        if t0.elapsed() > idle_timeout {
            bail!("bench pong: nobody connected within {:?}", idle_timeout);
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    pong_pub.update_connections().map_err(|e| anyhow!("bench/pong: update_connections: {e:?}"))?;

    let idle_ns = idle_timeout.as_nanos().min(u64::MAX as u128) as u64;
    let mut last_ping_ns = now_ns();
    let mut wakes = 0u32;
    loop {
        // Drain: echo every ping, stop on the stop message.
        let mut got = false;
        while let Some(s) = ping_sub.receive().map_err(|e| anyhow!("bench/ping: receive: {e:?}"))? {
            let ping = *s.payload();
            drop(s);
            if ping.header.tick == STOP_TICK {
                return Ok(());
            }
            pong_pub.send_copy(ping).map_err(|e| anyhow!("bench/pong: send: {e:?}"))?;
            if let Some((_, notifier, _)) = &event_ports {
                notifier.notify().map_err(|e| anyhow!("bench/pong: notify: {e:?}"))?;
            }
            got = true;
        }
        if got {
            last_ping_ns = now_ns();
            continue;
        }
        // Liveness checks only when idle (or rarely), never between a ping and its echo.
        let check = match &event_ports {
            Some((listener, _, _)) => {
                let n = listener.timed_wait(|_| {}, WAIT_SLICE).map_err(|e| anyhow!("bench/ping: wait: {e:?}"))?;
                wakes = wakes.wrapping_add(1);
                n == 0 || wakes % 1024 == 0
            }
            None => {
                std::hint::spin_loop();
                wakes = wakes.wrapping_add(1);
                wakes % 16_384 == 0
            }
        };
        if check {
            if shutdown::requested() {
                return Ok(());
            }
            if parent_gone() {
                bail!("bench pong: parent process is gone");
            }
            if now_ns() - last_ping_ns > idle_ns {
                bail!("bench pong: no ping for {:?}", idle_timeout);
            }
        }
    }
}

// ---------------------------------------------------------------------------
// Report and table
// ---------------------------------------------------------------------------

/// Both IPC round trips, `"ipc_roundtrip_us": {"event": {..}, "spin": {..}}`;
/// `null` for one that was not measured.
#[derive(Debug, Clone, PartialEq, Default, Serialize)]
pub struct IpcRoundTrips {
    pub event: Option<RoundTripResult>,
    pub spin: Option<RoundTripResult>,
}

/// `"rig_lockstep"` of the bench report.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LockstepBench {
    /// Plant ticks of the lockstep run.
    pub ticks: u64,
    /// Wall time of those ticks [s].
    pub wall_s: f64,
    /// `wall_s / ticks` [µs].
    pub per_tick_us: f64,
    /// `per_tick_us / ` the *mean* event-driven round trip of the same run
    /// (SPEC §12 target ≤ 1.3); `null` if the round trip was not measured.
    pub ratio_to_event_roundtrip: Option<f64>,
}

impl LockstepBench {
    /// Computes `per_tick_us` and the ratio to `event`'s mean round trip.
    pub fn new(ticks: u64, wall_s: f64, event: Option<&RoundTripResult>) -> Self {
        let per_tick_us = if ticks == 0 { 0.0 } else { wall_s * 1e6 / ticks as f64 };
        let ratio_to_event_roundtrip = event.and_then(|e| ratio(per_tick_us, e.mean));
        Self { ticks, wall_s, per_tick_us, ratio_to_event_roundtrip }
    }
}

/// The `rig bench --json` document (SPEC §13):
///
/// ```json
/// {"bare_loop": {"cycles":..,"deadline_misses":..,"max_consecutive_misses":..,
///                "wake_late_us":{..},"rt":{..}},
///  "ipc_roundtrip_us": {"event":{..},"spin":{..}},
///  "rig_realtime": { the "timing" object of summary.json } | null,
///  "rig_lockstep": {"ticks":..,"wall_s":..,"per_tick_us":..,
///                   "ratio_to_event_roundtrip":..} | null}
/// ```
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BenchReport {
    /// The OS floor: [`bare_loop`] (a superset of SPEC's `{cycles,
    /// deadline_misses, wake_late_us}`).
    pub bare_loop: BareLoopResult,
    /// The raw iceoryx2 round trips ([`ipc_roundtrip`]).
    pub ipc_roundtrip_us: IpcRoundTrips,
    /// Filled by the caller from a full realtime rig run: the `"timing"` object
    /// of that run's summary.json (`{"plant":{..},"actuator":{..},
    /// "controller":{..},"e2e_latency_us":{..}}`), kept as JSON so this module
    /// does not depend on the summary types. `null` when not run.
    pub rig_realtime: Option<serde_json::Value>,
    /// Filled by the caller from a full lockstep rig run ([`LockstepBench::new`]).
    /// `null` when not run.
    pub rig_lockstep: Option<LockstepBench>,
}

impl BenchReport {
    /// A report with the measurements of this module; the rig parts empty.
    pub fn new(bare_loop: BareLoopResult, event: Option<RoundTripResult>, spin: Option<RoundTripResult>) -> Self {
        Self { bare_loop, ipc_roundtrip_us: IpcRoundTrips { event, spin }, rig_realtime: None, rig_lockstep: None }
    }

    /// Wake-up lateness of one process of `rig_realtime` (`"plant"`, ...).
    pub fn realtime_wake_late_us(&self, process: &str) -> Option<Percentiles> {
        let v = self.rig_realtime.as_ref()?.get(process)?.get("wake_late_us")?;
        serde_json::from_value(v.clone()).ok()
    }

    /// The ratios of SPEC §12, computed from what is present.
    pub fn ratios(&self) -> BenchRatios {
        let bare_p99 = (self.bare_loop.cycles > 0).then_some(self.bare_loop.wake_late_us.p99);
        let plant_p99 = self.realtime_wake_late_us("plant").map(|p| p.p99);
        let event = self.ipc_roundtrip_us.event.as_ref().filter(|e| e.round_trips > 0);
        let per_tick = self.rig_lockstep.filter(|l| l.ticks > 0).map(|l| l.per_tick_us);
        let plant_misses = self.rig_realtime.as_ref().and_then(|v| {
            let p = v.get("plant")?;
            let cycles = p.get("cycles")?.as_f64()?;
            let misses = p.get("deadline_misses")?.as_f64()?;
            (cycles + misses > 0.0).then(|| misses * 10_000.0 / (cycles + misses))
        });
        BenchRatios {
            realtime_plant_wake_p99_to_bare_p99: plant_p99.zip(bare_p99).and_then(|(a, b)| ratio(a, b)),
            lockstep_per_tick_to_event_mean: per_tick.zip(event).and_then(|(t, e)| ratio(t, e.mean)),
            lockstep_per_tick_to_event_p50: per_tick.zip(event).and_then(|(t, e)| ratio(t, e.latency.p50)),
            realtime_plant_misses_per_10k: plant_misses,
            bare_loop_misses_per_10k: {
                let n = self.bare_loop.cycles + self.bare_loop.deadline_misses;
                (n > 0).then(|| self.bare_loop.deadline_misses as f64 * 10_000.0 / n as f64)
            },
        }
    }
}

/// The ratios [`render_table`] prints (`None` where a part is missing or a
/// denominator is 0).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct BenchRatios {
    /// Realtime plant wake-up lateness p99 / bare loop p99 (target ≤ 1).
    pub realtime_plant_wake_p99_to_bare_p99: Option<f64>,
    /// Lockstep cost per tick / mean event round trip (target ≤ 1.3).
    pub lockstep_per_tick_to_event_mean: Option<f64>,
    /// Lockstep cost per tick / median event round trip.
    pub lockstep_per_tick_to_event_p50: Option<f64>,
    /// Realtime plant deadline misses per 10 000 deadlines (target ≤ 1).
    pub realtime_plant_misses_per_10k: Option<f64>,
    /// Bare loop deadline misses per 10 000 deadlines (the floor).
    pub bare_loop_misses_per_10k: Option<f64>,
}

fn ratio(a: f64, b: f64) -> Option<f64> {
    (a.is_finite() && b.is_finite() && b > 0.0).then(|| a / b)
}

fn fmt_num(x: f64) -> String {
    if !x.is_finite() {
        "—".into()
    } else if x.abs() < 10.0 {
        format!("{x:.2}")
    } else if x.abs() < 1000.0 {
        format!("{x:.1}")
    } else {
        format!("{x:.0}")
    }
}

fn fmt_opt(x: Option<f64>) -> String {
    x.map(fmt_num).unwrap_or_else(|| "—".into())
}

/// The side-by-side table of `rig bench` (plain text, fixed-width columns),
/// followed by the ratios against the SPEC §12 targets. Missing parts show "—".
pub fn render_table(r: &BenchReport) -> String {
    struct Row {
        label: String,
        n: Option<u64>,
        p: Option<Percentiles>,
        mean: Option<f64>,
        misses: Option<u64>,
    }
    let mut rows = Vec::new();
    let b = &r.bare_loop;
    rows.push(Row {
        label: "bare loop 1 kHz, wake-up lateness".into(),
        n: Some(b.cycles),
        p: (b.cycles > 0).then_some(b.wake_late_us),
        mean: None,
        misses: Some(b.deadline_misses),
    });
    for (label, rt) in [("iceoryx2 round trip, event", &r.ipc_roundtrip_us.event), ("iceoryx2 round trip, spin", &r.ipc_roundtrip_us.spin)] {
        rows.push(Row {
            label: label.into(),
            n: rt.as_ref().map(|x| x.round_trips),
            p: rt.as_ref().filter(|x| x.round_trips > 0).map(|x| x.latency),
            mean: rt.as_ref().filter(|x| x.round_trips > 0).map(|x| x.mean),
            misses: None,
        });
    }
    match &r.rig_realtime {
        Some(v) => {
            for process in ["plant", "actuator", "controller"] {
                let Some(pv) = v.get(process) else { continue };
                rows.push(Row {
                    label: format!("rig realtime, {process} wake-up lateness"),
                    n: pv.get("cycles").and_then(|x| x.as_u64()),
                    p: r.realtime_wake_late_us(process),
                    mean: None,
                    misses: pv.get("deadline_misses").and_then(|x| x.as_u64()),
                });
            }
            if let Some(e2e) = v.get("e2e_latency_us").and_then(|x| serde_json::from_value::<Percentiles>(x.clone()).ok()) {
                rows.push(Row { label: "rig realtime, end-to-end latency".into(), n: None, p: Some(e2e), mean: None, misses: None });
            }
        }
        None => rows.push(Row { label: "rig realtime (not run)".into(), n: None, p: None, mean: None, misses: None }),
    }
    match &r.rig_lockstep {
        Some(l) => rows.push(Row { label: "rig lockstep, cost per tick".into(), n: Some(l.ticks), p: None, mean: Some(l.per_tick_us), misses: None }),
        None => rows.push(Row { label: "rig lockstep (not run)".into(), n: None, p: None, mean: None, misses: None }),
    }

    let w = rows.iter().map(|r| r.label.chars().count()).max().unwrap_or(0).max(20);
    let mut out = String::new();
    let _ = writeln!(
        out,
        "{:<w$} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9} {:>7}",
        "all times in µs", "n", "min", "p50", "p99", "p99.9", "max", "mean", "misses"
    );
    let _ = writeln!(out, "{}", "-".repeat(w + 1 + 9 * 7 + 1 + 7));
    for row in &rows {
        let n = row.n.map(|n| n.to_string()).unwrap_or_else(|| "—".into());
        let p = |f: fn(&Percentiles) -> f64| fmt_opt(row.p.as_ref().map(f));
        let misses = row.misses.map(|m| m.to_string()).unwrap_or_else(|| "".into());
        let _ = writeln!(
            out,
            "{:<w$} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9} {:>7}",
            row.label,
            n,
            p(|p| p.min),
            p(|p| p.p50),
            p(|p| p.p99),
            p(|p| p.p999),
            p(|p| p.max),
            fmt_opt(row.mean),
            misses
        );
    }
    let q = r.ratios();
    out.push('\n');
    let _ = writeln!(out, "ratios (same run)                                   value   target (SPEC §12)");
    let line = |out: &mut String, label: &str, v: Option<f64>, target: &str| {
        let _ = writeln!(out, "  {label:<48} {:>7}   {target}", fmt_opt(v));
    };
    line(&mut out, "rig realtime plant wake p99 / bare loop p99", q.realtime_plant_wake_p99_to_bare_p99, "≤ 1.0");
    line(&mut out, "rig lockstep per tick / event round trip mean", q.lockstep_per_tick_to_event_mean, "≤ 1.3");
    line(&mut out, "rig lockstep per tick / event round trip p50", q.lockstep_per_tick_to_event_p50, "");
    line(&mut out, "rig realtime plant misses per 10 000 cycles", q.realtime_plant_misses_per_10k, "≤ 1");
    line(&mut out, "bare loop misses per 10 000 cycles (floor)", q.bare_loop_misses_per_10k, "");
    for w in &r.bare_loop.rt.warnings {
        let _ = writeln!(out, "warning (bare loop): {w}");
    }
    out
}

// ---------------------------------------------------------------------------
// CPU load (`rig bench --load N`)
// ---------------------------------------------------------------------------

/// Background CPU load started by [`spawn_cpu_load`]; stops and joins its
/// threads when dropped.
#[derive(Debug)]
pub struct LoadGuard {
    stop: Arc<AtomicBool>,
    threads: Vec<JoinHandle<()>>,
}

impl LoadGuard {
    /// Number of busy threads running.
    pub fn threads(&self) -> usize {
        self.threads.len()
    }
}

impl Drop for LoadGuard {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

/// Starts `n` threads that burn CPU (a tight integer loop, no memory traffic
/// to speak of, no syscalls) until the returned guard is dropped — the
/// `--load N` of `rig bench`, to measure under load (SPEC §10, "CPU load").
///
/// The threads run at normal priority (SCHED_OTHER, not pinned, inheriting
/// nothing from [`rt::apply`], which changes only the thread that calls
/// it): an ordinary competing workload, like `stress-ng --cpu N`, so a loop
/// with SCHED_FIFO priority preempts them and one without competes with them
/// for the 2 cores. `n == 0` starts nothing. Threads that cannot be started
/// (resource limits) are skipped; [`LoadGuard::threads`] tells how many run.
///
/// ```ignore
/// let _load = spawn_cpu_load(2);
/// let bare = bare_loop(10.0, &knobs); // measured under load
/// // load stops here
/// ```
pub fn spawn_cpu_load(n: usize) -> LoadGuard {
    let stop = Arc::new(AtomicBool::new(false));
    let threads = (0..n)
        .filter_map(|i| {
            let stop = Arc::clone(&stop);
            std::thread::Builder::new()
                .name(format!("bench-load-{i}"))
                .spawn(move || {
                    let mut x: u64 = 0x9e37_79b9_7f4a_7c15 ^ i as u64;
                    while !stop.load(Ordering::Relaxed) {
                        for _ in 0..1024 {
                            // xorshift: cheap, and the optimiser cannot drop it
                            x ^= x << 13;
                            x ^= x >> 7;
                            x ^= x << 17;
                        }
                        std::hint::black_box(x);
                    }
                })
                .ok()
        })
        .collect();
    LoadGuard { stop, threads }
}
