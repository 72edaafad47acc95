//! The iceoryx2 round trip: ping-pong of a `Sensors` payload with a child
//! process over the services of [`hil_bus::services::bench`].

use std::path::Path;
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::Duration;

use anyhow::{anyhow, bail, Context as _};
use hdrhistogram::Histogram;
use hil_bus::rt::{self, now_ns, RtKnobs, RtObtained};
use hil_bus::services::bench::{Ping, Pong, PING_EVENT, PONG_EVENT};
use hil_bus::services::{
    cleanup_stale, instance_config, wait_for_listeners, wait_for_subscribers, Bus, EventListener,
    EventNotifier, EventService, TopicPublisher, TopicService, TopicSubscriber,
};
use hil_bus::shutdown;
use hil_bus::timing::{percentiles_us, HIST_MAX_NS};
use hil_core::msg::{Header, Percentiles, Sensors};
use iceoryx2::port::update_connections::UpdateConnections as _;
use iceoryx2::prelude::PortFactory as _;
use serde::{Deserialize, Serialize};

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
            _ => Err(format!(
                "round-trip mode \"{s}\": expected \"event\" or \"spin\""
            )),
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
    /// RT knobs both sides applied ([`ipc_roundtrip_rt`]); `null` = none.
    #[serde(default)]
    pub knobs: Option<RtKnobs>,
    /// What the OS granted the measuring (ping) thread.
    #[serde(default)]
    pub ping_rt: Option<RtObtained>,
}

/// Environment variable carrying the RT knobs (JSON [`RtKnobs`]) to the pong
/// child; [`pong_main`] applies them before it connects.
pub const PONG_KNOBS_ENV: &str = "RIG_BENCH_PONG_KNOBS";

/// The knobs a round trip in `mode` runs with: as given for event mode; for
/// spin mode without SCHED_FIFO and spin tail, because two busy-polling
/// SCHED_FIFO threads on a 2-core machine would take both cores from
/// everything else for the whole measurement (the kernel's RT throttling
/// then stalls them for 50 ms every second, which is all one would measure).
pub fn roundtrip_knobs(knobs: &RtKnobs, mode: RoundTripMode) -> RtKnobs {
    match mode {
        RoundTripMode::Event => knobs.clone(),
        RoundTripMode::Spin => RtKnobs {
            rt_priority: None,
            spin_us: 0,
            ..knobs.clone()
        },
    }
}

/// [`ipc_roundtrip`] with RT knobs on both sides ([`roundtrip_knobs`]): the
/// ping side runs in a thread of its own that applies them first, the pong
/// child applies them from [`PONG_KNOBS_ENV`].
pub fn ipc_roundtrip_rt(
    amount: RoundTrips,
    mode: RoundTripMode,
    pong_exe: &Path,
    instance_id: &str,
    knobs: &RtKnobs,
) -> anyhow::Result<RoundTripResult> {
    let knobs = roundtrip_knobs(knobs, mode);
    let mut cmd = pong_command(pong_exe, instance_id, mode);
    cmd.env(PONG_KNOBS_ENV, serde_json::to_string(&knobs)?);
    let id = instance_id.to_string();
    let thread_knobs = knobs.clone();
    let handle = std::thread::Builder::new()
        .name("bench-ping".into())
        .spawn(move || {
            let got = rt::apply(&thread_knobs);
            ipc_roundtrip_with(amount, mode, &id, cmd).map(|r| (r, got))
        })?;
    let (mut r, got) = handle
        .join()
        .unwrap_or_else(|panic| std::panic::resume_unwind(panic))?;
    r.knobs = Some(knobs);
    r.ping_rt = Some(got);
    Ok(r)
}

/// The default pong command: `pong_exe __bench-pong --instance ID --mode M`.
/// `pong_exe` is normally the `rig` binary itself (`std::env::current_exe()`).
pub fn pong_command(pong_exe: &Path, instance_id: &str, mode: RoundTripMode) -> Command {
    let mut cmd = Command::new(pong_exe);
    cmd.args([
        PONG_SUBCOMMAND,
        "--instance",
        instance_id,
        "--mode",
        mode.as_str(),
    ]);
    cmd
}

/// Measures the iceoryx2 round trip between this process and a pong child
/// started as `pong_exe __bench-pong --instance ID --mode M` (see
/// [`pong_command`], [`ipc_roundtrip_with`]).
pub fn ipc_roundtrip(
    amount: RoundTrips,
    mode: RoundTripMode,
    pong_exe: &Path,
    instance_id: &str,
) -> anyhow::Result<RoundTripResult> {
    ipc_roundtrip_with(
        amount,
        mode,
        instance_id,
        pong_command(pong_exe, instance_id, mode),
    )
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
pub fn ipc_roundtrip_with(
    amount: RoundTrips,
    mode: RoundTripMode,
    instance_id: &str,
    pong: Command,
) -> anyhow::Result<RoundTripResult> {
    if let RoundTrips::Seconds(s) = amount {
        if !(s.is_finite() && s >= 0.0) {
            bail!("ipc round trip: seconds must be a non-negative number, got {s}");
        }
    }
    let cfg = instance_config(instance_id)?;
    cleanup_stale(&cfg).context("cleaning stale bench resources")?;
    let bus = Bus::open(instance_id, "bench-ping")?;
    let ports = PingPorts::open(&bus, mode)?;
    let mut child = PongChild::spawn(pong).context("starting the bench pong process")?;
    ports.wait_for_pong(mode, &mut child)?;

    // A session id of our own, so echoes of anything else are recognised.
    let session_id = (u64::from(std::process::id()) << 32) ^ (now_ns() & 0xffff_ffff) | 1;
    let mut pinger = Pinger {
        ports: &ports,
        session_id,
        stray: 0,
    };
    let run = pinger.measure(amount, &mut child);
    // Stop the child on every path, then reap it.
    ports.stop_pong(session_id);
    let pong_pid = child.pid();
    let status = child.finish(STOP_GRACE);
    let (hist, sum_ns) = run?;
    let status = status.context("reaping the bench pong process")?;
    let n = hist.len();
    Ok(RoundTripResult {
        mode,
        round_trips: n,
        warmup: IPC_WARMUP_ROUND_TRIPS,
        mean: if n == 0 {
            0.0
        } else {
            sum_ns as f64 / n as f64 / 1000.0
        },
        latency: percentiles_us(&hist),
        stray_samples: pinger.stray,
        pong_pid,
        pong_exit_code: status.code(),
        knobs: None,
        ping_rt: None,
    })
}

/// The measuring side's ports: `bench/ping` publisher, `bench/pong`
/// subscriber, both services (to see the child's ports), and in event mode
/// the `bench/ping` notifier and `bench/pong` listener.
struct PingPorts {
    ping_pub: TopicPublisher<Sensors>,
    pong_sub: TopicSubscriber<Sensors>,
    ping_topic: TopicService<Sensors>,
    pong_topic: TopicService<Sensors>,
    ping_event: EventService,
    pong_event: EventService,
    event_ports: Option<(EventNotifier, EventListener)>,
}

impl PingPorts {
    /// Opens them on `bus` (the event ports in event mode only).
    fn open(bus: &Bus, mode: RoundTripMode) -> anyhow::Result<Self> {
        let ping_pub = bus.publisher::<Ping>()?;
        let pong_sub = bus.subscriber::<Pong>()?;
        let ping_topic = bus.topic::<Ping>()?;
        let pong_topic = bus.topic::<Pong>()?;
        let (ping_event, pong_event) = (bus.event(&PING_EVENT)?, bus.event(&PONG_EVENT)?);
        let event_ports = match mode {
            RoundTripMode::Event => Some((bus.notifier(&PING_EVENT)?, bus.listener(&PONG_EVENT)?)),
            RoundTripMode::Spin => None,
        };
        Ok(PingPorts {
            ping_pub,
            pong_sub,
            ping_topic,
            pong_topic,
            ping_event,
            pong_event,
            event_ports,
        })
    }

    /// Waits until the child's ports are there, failing fast if it exits,
    /// then connects the ping publisher to its subscriber.
    fn wait_for_pong(&self, mode: RoundTripMode, child: &mut PongChild) -> anyhow::Result<()> {
        let t_connect = std::time::Instant::now();
        loop {
            let connected = wait_for_subscribers(&self.ping_topic, 1, Duration::ZERO)
                && self.pong_topic.dynamic_config().number_of_publishers() >= 1
                && (mode == RoundTripMode::Spin
                    || (wait_for_listeners(&self.ping_event, 1, Duration::ZERO)
                        && self.pong_event.dynamic_config().number_of_notifiers() >= 1));
            if connected {
                break;
            }
            child.check_alive()?;
            if t_connect.elapsed() > CONNECT_TIMEOUT {
                bail!(
                    "bench pong process did not connect within {} s",
                    CONNECT_TIMEOUT.as_secs()
                );
            }
            if shutdown::requested() {
                bail!("interrupted");
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        // Make sure the child's subscriber is connected before the first sample.
        self.ping_pub
            .update_connections()
            .map_err(|e| anyhow!("bench/ping: update_connections: {e:?}"))
    }

    /// The stop message (and its notification), best effort.
    fn stop_pong(&self, session_id: u64) {
        let stop = Sensors {
            header: Header {
                session_id,
                tick: STOP_TICK,
                ..Default::default()
            },
            ..Default::default()
        };
        let _ = self.ping_pub.send_copy(stop);
        if let Some((notifier, _)) = &self.event_ports {
            let _ = notifier.notify();
        }
    }
}

/// The measuring side's round trips in one session.
struct Pinger<'a> {
    ports: &'a PingPorts,
    session_id: u64,
    /// Samples that did not answer the ping in flight.
    stray: u64,
}

impl Pinger<'_> {
    /// The warm-up, then the measured round trips: their histogram and the
    /// sum of their times [ns].
    fn measure(
        &mut self,
        amount: RoundTrips,
        child: &mut PongChild,
    ) -> anyhow::Result<(Histogram<u64>, u128)> {
        let mut hist =
            Histogram::<u64>::new_with_bounds(1, HIST_MAX_NS, 3).expect("valid histogram bounds");
        let mut sum_ns: u128 = 0;
        let mut tick = 0u64;
        for _ in 0..IPC_WARMUP_ROUND_TRIPS {
            self.round_trip(tick, child)?;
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
            let ns = self.round_trip(tick, child)?;
            tick += 1;
            measured += 1;
            sum_ns += u128::from(ns);
            hist.saturating_record(ns.max(1));
        }
        Ok((hist, sum_ns))
    }

    /// One round trip [ns]: publish a sample of `tick` [+ notify], wait for
    /// the child's echo of it (checking the child and the time while waiting).
    fn round_trip(&mut self, tick: u64, child: &mut PongChild) -> anyhow::Result<u64> {
        let ports = self.ports;
        let ping = Sensors {
            header: Header {
                session_id: self.session_id,
                tick,
                sent_ns: now_ns(),
                ..Default::default()
            },
            ..Default::default()
        };
        let t0 = now_ns();
        ports
            .ping_pub
            .send_copy(ping)
            .map_err(|e| anyhow!("bench/ping: send: {e:?}"))?;
        if let Some((notifier, _)) = &ports.event_ports {
            notifier
                .notify()
                .map_err(|e| anyhow!("bench/ping: notify: {e:?}"))?;
        }
        let mut polls = 0u32;
        loop {
            if let Some(s) = ports
                .pong_sub
                .receive()
                .map_err(|e| anyhow!("bench/pong: receive: {e:?}"))?
            {
                let h = s.payload().header;
                if h.session_id == self.session_id && h.tick == tick {
                    return Ok(now_ns() - t0);
                }
                self.stray += 1;
                continue;
            }
            let check = match &ports.event_ports {
                Some((_, listener)) => {
                    let n = listener
                        .timed_wait(|_| {}, WAIT_SLICE)
                        .map_err(|e| anyhow!("bench/pong: wait: {e:?}"))?;
                    n == 0 // a wait slice passed without any notification
                }
                None => {
                    std::hint::spin_loop();
                    polls = polls.wrapping_add(1);
                    polls.is_multiple_of(65_536)
                }
            };
            if check {
                let waited = now_ns() - t0;
                if waited > WAIT_SLICE.as_nanos() as u64 {
                    child.check_alive()?;
                }
                if waited > ROUND_TRIP_TIMEOUT_NS {
                    bail!(
                        "bench pong process did not answer round trip {tick} within {} s",
                        ROUND_TRIP_TIMEOUT_NS / 1_000_000_000
                    );
                }
                if shutdown::requested() {
                    bail!("interrupted");
                }
            }
        }
    }
}

/// The pong child: reaped (and killed first if still running) when dropped.
struct PongChild {
    child: Option<Child>,
    pid: u32,
}

impl PongChild {
    fn spawn(mut cmd: Command) -> std::io::Result<Self> {
        use std::os::unix::process::CommandExt as _;
        // stderr as the caller set it (default: inherited).
        cmd.stdin(Stdio::null()).stdout(Stdio::null());
        let parent = std::process::id() as libc::pid_t;
        // SAFETY: the closure runs between fork and exec and calls only
        // async-signal-safe functions (prctl, getppid, _exit).
        unsafe {
            cmd.pre_exec(move || {
                // Die with the thread that started us...
                if libc::prctl(
                    libc::PR_SET_PDEATHSIG,
                    libc::SIGKILL as libc::c_ulong,
                    0,
                    0,
                    0,
                ) != 0
                {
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
        Ok(Self {
            child: Some(child),
            pid,
        })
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
pub fn pong_main_with(
    instance_id: &str,
    mode: RoundTripMode,
    idle_timeout: Duration,
) -> anyhow::Result<()> {
    shutdown::install().context("installing the signal handler")?;
    apply_pong_knobs()?;
    let parent = std::os::unix::process::parent_id();
    let parent_gone = || std::os::unix::process::parent_id() != parent;
    let cfg = instance_config(instance_id)?;
    cleanup_stale(&cfg).context("cleaning stale bench resources")?;
    let bus = Bus::open(instance_id, "bench-pong")?;
    let ports = PongPorts::open(&bus, mode)?;
    if !ports.wait_for_ping(idle_timeout, &parent_gone)? {
        return Ok(());
    }
    ports.echo_until_stop(idle_timeout, &parent_gone)
}

/// The RT knobs the parent passed in [`PONG_KNOBS_ENV`], applied (what the
/// OS refused is a warning).
fn apply_pong_knobs() -> anyhow::Result<()> {
    if let Ok(text) = std::env::var(PONG_KNOBS_ENV) {
        let knobs: RtKnobs = serde_json::from_str(&text)
            .with_context(|| format!("{PONG_KNOBS_ENV}: not RT knobs: {text}"))?;
        for w in rt::apply(&knobs).warnings {
            eprintln!("bench pong: warning: {w}");
        }
    }
    Ok(())
}

/// The pong child's ports: `bench/ping` subscriber, `bench/pong` publisher
/// and its service, and in event mode the `bench/ping` listener, the
/// `bench/pong` notifier and its service.
struct PongPorts {
    ping_sub: TopicSubscriber<Sensors>,
    pong_pub: TopicPublisher<Sensors>,
    pong_topic: TopicService<Sensors>,
    event_ports: Option<(EventListener, EventNotifier, EventService)>,
}

impl PongPorts {
    /// Opens them on `bus` (the event ports in event mode only).
    fn open(bus: &Bus, mode: RoundTripMode) -> anyhow::Result<Self> {
        let ping_sub = bus.subscriber::<Ping>()?;
        let pong_pub = bus.publisher::<Pong>()?;
        let pong_topic = bus.topic::<Pong>()?;
        let event_ports = match mode {
            RoundTripMode::Event => Some((
                bus.listener(&PING_EVENT)?,
                bus.notifier(&PONG_EVENT)?,
                bus.event(&PONG_EVENT)?,
            )),
            RoundTripMode::Spin => None,
        };
        Ok(PongPorts {
            ping_sub,
            pong_pub,
            pong_topic,
            event_ports,
        })
    }

    /// Waits for the parent's ports (they exist before we are started),
    /// then connects the pong publisher. `false`: a shutdown came first.
    fn wait_for_ping(
        &self,
        idle_timeout: Duration,
        parent_gone: &impl Fn() -> bool,
    ) -> anyhow::Result<bool> {
        let t0 = std::time::Instant::now();
        loop {
            let connected = wait_for_subscribers(&self.pong_topic, 1, Duration::ZERO)
                && self
                    .event_ports
                    .as_ref()
                    .is_none_or(|(_, _, svc)| wait_for_listeners(svc, 1, Duration::ZERO));
            if connected {
                break;
            }
            if parent_gone() {
                bail!("bench pong: parent process is gone");
            }
            if shutdown::requested() {
                return Ok(false);
            }
            if t0.elapsed() > idle_timeout {
                bail!("bench pong: nobody connected within {:?}", idle_timeout);
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        self.pong_pub
            .update_connections()
            .map_err(|e| anyhow!("bench/pong: update_connections: {e:?}"))?;
        Ok(true)
    }

    /// Echoes every ping until the stop message, a shutdown, the parent
    /// gone or no ping for `idle_timeout`.
    fn echo_until_stop(
        &self,
        idle_timeout: Duration,
        parent_gone: &impl Fn() -> bool,
    ) -> anyhow::Result<()> {
        let idle_ns = idle_timeout.as_nanos().min(u64::MAX as u128) as u64;
        let mut last_ping_ns = now_ns();
        let mut wakes = 0u32;
        loop {
            match self.echo_pending()? {
                Echoed::Stop => return Ok(()),
                Echoed::Pings => {
                    last_ping_ns = now_ns();
                    continue;
                }
                Echoed::Nothing => {}
            }
            // Liveness checks only when idle (or rarely), never between a ping and its echo.
            let check = match &self.event_ports {
                Some((listener, _, _)) => {
                    let n = listener
                        .timed_wait(|_| {}, WAIT_SLICE)
                        .map_err(|e| anyhow!("bench/ping: wait: {e:?}"))?;
                    wakes = wakes.wrapping_add(1);
                    n == 0 || wakes.is_multiple_of(1024)
                }
                None => {
                    std::hint::spin_loop();
                    wakes = wakes.wrapping_add(1);
                    wakes.is_multiple_of(16_384)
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

    /// Drains `bench/ping`: echoes every ping [+ notify], up to the stop message.
    fn echo_pending(&self) -> anyhow::Result<Echoed> {
        let mut got = false;
        while let Some(s) = self
            .ping_sub
            .receive()
            .map_err(|e| anyhow!("bench/ping: receive: {e:?}"))?
        {
            let ping = *s.payload();
            drop(s);
            if ping.header.tick == STOP_TICK {
                return Ok(Echoed::Stop);
            }
            self.pong_pub
                .send_copy(ping)
                .map_err(|e| anyhow!("bench/pong: send: {e:?}"))?;
            if let Some((_, notifier, _)) = &self.event_ports {
                notifier
                    .notify()
                    .map_err(|e| anyhow!("bench/pong: notify: {e:?}"))?;
            }
            got = true;
        }
        Ok(if got { Echoed::Pings } else { Echoed::Nothing })
    }
}

/// What one drain of `bench/ping` found.
enum Echoed {
    /// The stop message.
    Stop,
    /// Pings, echoed.
    Pings,
    Nothing,
}
