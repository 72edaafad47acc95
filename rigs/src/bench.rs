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
use hil_bus::rt::{self, now_ns, PeriodicTimer, RtKnobs, RtObtained, WakeLog};
use hil_bus::services::{
    self, cleanup_stale, instance_config, wait_for_listeners, wait_for_subscribers, Bus, EventSpec,
    Topic, TopicSpec,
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

fn seconds_to_cycles(seconds: f64) -> u64 {
    if seconds.is_finite() && seconds > 0.0 {
        (seconds * 1e9 / BARE_LOOP_PERIOD_NS as f64).round() as u64
    } else {
        0
    }
}

fn run_bare_loop(deadlines: u64, knobs: &RtKnobs) -> BareLoopResult {
    let mut wake_log = WakeLog::with_capacity(deadlines.min(rt::WAKE_LOG_CAPACITY as u64) as usize);
    let rt = rt::apply(knobs);
    let mut stats = LoopStats::new(BARE_LOOP_PERIOD_NS);
    if deadlines > 0 {
        // First deadline one period ahead: the set-up above is not measured.
        let mut timer = PeriodicTimer::new(now_ns() + BARE_LOOP_PERIOD_NS, BARE_LOOP_PERIOD_NS);
        timer.set_spin_ns(knobs.spin_ns());
        loop {
            timer.wait_next();
            let Some(mut t) = timer.end_cycle() else {
                break;
            };
            // Releases skipped past the end of the span are not this loop's
            // misses (a very late last wake would otherwise overshoot).
            t.missed_deadlines = t.missed_deadlines.min(deadlines - (t.cycle + 1));
            stats.on_cycle_end(&t);
            wake_log.record(&t);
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

// ---------------------------------------------------------------------------
// cyclictest (rt-tests), when installed
// ---------------------------------------------------------------------------

/// Largest latency cyclictest's histogram tracks in the bench [µs] (`-h`).
pub const CYCLICTEST_HIST_MAX_US: u64 = 100_000;

/// The real `cyclictest` run by `rig bench` next to [`bare_loop`], with the
/// same interval (1 ms), priority and CPUs, for as many loops.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CyclictestResult {
    /// The exact command line.
    pub command: String,
    pub cycles: u64,
    /// min/max as cyclictest reports them; p50/p99/p99.9 from its 1 µs histogram [µs].
    pub wake_late_us: Percentiles,
    /// cyclictest's own mean [µs].
    pub avg_us: f64,
    /// Wake-ups one whole period (1 ms) or more late: the cycles our loops
    /// would count as missed deadlines. cyclictest does not skip releases, so
    /// one late wake is one count here.
    pub late_by_a_period: u64,
    /// Samples beyond the histogram's range ([`CYCLICTEST_HIST_MAX_US`]).
    pub histogram_overflows: u64,
    pub histogram_us: HistogramUs,
}

/// Runs `program` (normally `"cyclictest"`) for `seconds` at 1 ms with the
/// priority and CPUs of `knobs` (`-p`, `-a`; no `-p` means SCHED_OTHER, as the
/// bare loop), writing its JSON to `json_path`. `Ok(None)` when the program is
/// not installed; an error when it ran but failed or its output is unreadable.
///
/// `dma_latency_us`: the PM QoS limit the rest of the bench runs under;
/// cyclictest requests it too (`--latency`), and with `None` it is told not
/// to tune the system at all (`--default-system`; by default it would hold
/// `/dev/cpu_dma_latency` at 0 and measure a better-tuned machine than the
/// rig's).
pub fn cyclictest(
    program: &str,
    seconds: f64,
    knobs: &RtKnobs,
    dma_latency_us: Option<i32>,
    json_path: &Path,
) -> anyhow::Result<Option<CyclictestResult>> {
    let loops = seconds_to_cycles(seconds).max(1);
    let mut args: Vec<String> = vec![
        "-q".into(),
        "-i".into(),
        "1000".into(),
        "-l".into(),
        loops.to_string(),
    ];
    match dma_latency_us {
        Some(v) => args.push(format!("--latency={v}")),
        None => args.push("--default-system".into()),
    }
    args.push("-h".into());
    args.push(CYCLICTEST_HIST_MAX_US.to_string());
    args.push("--histfile=/dev/null".into());
    if let Some(p) = knobs.rt_priority {
        args.push("-p".into());
        args.push(p.to_string());
    }
    if knobs.mlockall {
        args.push("-m".into());
    }
    if let Some(cpus) = &knobs.cpus {
        args.push("-a".into());
        args.push(
            cpus.iter()
                .map(|c| c.to_string())
                .collect::<Vec<_>>()
                .join(","),
        );
    }
    args.push(format!("--json={}", json_path.display()));
    let command = std::iter::once(program.to_string())
        .chain(args.iter().cloned())
        .collect::<Vec<_>>()
        .join(" ");
    let out = match Command::new(program)
        .args(&args)
        .stdin(Stdio::null())
        .output()
    {
        Ok(o) => o,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(anyhow!("{program}: {e}")),
    };
    if !out.status.success() {
        bail!(
            "`{command}` failed ({}): {}",
            out.status,
            plant_rt::params::one_line(&String::from_utf8_lossy(&out.stderr))
        );
    }
    let text = std::fs::read_to_string(json_path)
        .with_context(|| format!("reading {}", json_path.display()))?;
    parse_cyclictest_json(&text, command).map(Some)
}

/// Reads cyclictest's `--json` output (thread 0): cycles, min, avg, max and
/// the 1 µs histogram.
pub fn parse_cyclictest_json(text: &str, command: String) -> anyhow::Result<CyclictestResult> {
    let v: serde_json::Value = serde_json::from_str(text).context("cyclictest JSON")?;
    let t = v
        .pointer("/thread/0")
        .ok_or_else(|| anyhow!("cyclictest JSON: no thread 0"))?;
    let num = |k: &str| {
        t.get(k)
            .and_then(|x| x.as_f64())
            .ok_or_else(|| anyhow!("cyclictest JSON: thread 0 has no {k}"))
    };
    let cycles = num("cycles")? as u64;
    let mut hist: HistogramUs = t
        .get("histogram")
        .and_then(|h| h.as_object())
        .map(|h| {
            h.iter()
                .filter_map(|(k, n)| Some([k.parse().ok()?, n.as_u64()?]))
                .filter(|b| b[1] > 0)
                .collect()
        })
        .unwrap_or_default();
    hist.sort_unstable();
    let in_hist: u64 = hist.iter().map(|b| b[1]).sum();
    let overflows = cycles.saturating_sub(in_hist);
    let max = num("max")?;
    let mut p = histogram_percentiles(&hist, overflows, max);
    p.min = num("min")?;
    p.max = max;
    let period_us = BARE_LOOP_PERIOD_NS / 1000;
    let late_by_a_period = hist
        .iter()
        .filter(|b| b[0] >= period_us)
        .map(|b| b[1])
        .sum::<u64>()
        + overflows;
    Ok(CyclictestResult {
        command,
        cycles,
        wake_late_us: p,
        avg_us: num("avg")?,
        late_by_a_period,
        histogram_overflows: overflows,
        histogram_us: hist,
    })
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
    TopicSpec {
        name,
        history_size: 0,
        subscriber_max_buffer_size: 16,
        max_publishers: 2,
        max_subscribers: 2,
        max_nodes: 8,
    }
}

/// Event services of the same names (allowed by iceoryx2), for [`RoundTripMode::Event`].
const PING_EVENT: EventSpec = EventSpec {
    name: "bench/ping",
    max_notifiers: 2,
    max_listeners: 2,
    max_nodes: 8,
};
const PONG_EVENT: EventSpec = EventSpec {
    name: "bench/pong",
    max_notifiers: 2,
    max_listeners: 2,
    max_nodes: 8,
};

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
                || (wait_for_listeners(&ping_event, 1, Duration::ZERO)
                    && pong_event.dynamic_config().number_of_notifiers() >= 1));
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
    ping_pub
        .update_connections()
        .map_err(|e| anyhow!("bench/ping: update_connections: {e:?}"))?;

    // A session id of our own, so echoes of anything else are recognised.
    let session_id = (u64::from(std::process::id()) << 32) ^ (now_ns() & 0xffff_ffff) | 1;
    let mut hist =
        Histogram::<u64>::new_with_bounds(1, HIST_MAX_NS, 3).expect("valid histogram bounds");
    let mut sum_ns: u128 = 0;
    let mut stray = 0u64;
    let mut tick = 0u64;

    let one = |tick: u64, stray: &mut u64, child: &mut PongChild| -> anyhow::Result<u64> {
        let ping = Sensors {
            header: Header {
                session_id,
                tick,
                sent_ns: now_ns(),
                ..Default::default()
            },
            ..Default::default()
        };
        let t0 = now_ns();
        ping_pub
            .send_copy(ping)
            .map_err(|e| anyhow!("bench/ping: send: {e:?}"))?;
        if let Some((notifier, _)) = &event_ports {
            notifier
                .notify()
                .map_err(|e| anyhow!("bench/ping: notify: {e:?}"))?;
        }
        let mut polls = 0u32;
        loop {
            if let Some(s) = pong_sub
                .receive()
                .map_err(|e| anyhow!("bench/pong: receive: {e:?}"))?
            {
                let h = s.payload().header;
                if h.session_id == session_id && h.tick == tick {
                    return Ok(now_ns() - t0);
                }
                *stray += 1;
                continue;
            }
            let check = match &event_ports {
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
    let stop = Sensors {
        header: Header {
            session_id,
            tick: STOP_TICK,
            ..Default::default()
        },
        ..Default::default()
    };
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
        mean: if n == 0 {
            0.0
        } else {
            sum_ns as f64 / n as f64 / 1000.0
        },
        latency: percentiles_us(&hist),
        stray_samples: stray,
        pong_pid,
        pong_exit_code: status.code(),
        knobs: None,
        ping_rt: None,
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
    if let Ok(text) = std::env::var(PONG_KNOBS_ENV) {
        let knobs: RtKnobs = serde_json::from_str(&text)
            .with_context(|| format!("{PONG_KNOBS_ENV}: not RT knobs: {text}"))?;
        for w in rt::apply(&knobs).warnings {
            eprintln!("bench pong: warning: {w}");
        }
    }
    let parent = std::os::unix::process::parent_id();
    let parent_gone = || std::os::unix::process::parent_id() != parent;
    let cfg = instance_config(instance_id)?;
    cleanup_stale(&cfg).context("cleaning stale bench resources")?;
    let bus = Bus::open(instance_id, "bench-pong")?;
    let ping_sub = bus.subscriber::<PingTopic>()?;
    let pong_pub = bus.publisher::<PongTopic>()?;
    let pong_topic = bus.topic::<PongTopic>()?;
    let event_ports = match mode {
        RoundTripMode::Event => Some((
            bus.listener(&PING_EVENT)?,
            bus.notifier(&PONG_EVENT)?,
            bus.event(&PONG_EVENT)?,
        )),
        RoundTripMode::Spin => None,
    };

    // Wait for the parent's ports (they exist before we are started).
    let t0 = std::time::Instant::now();
    loop {
        let connected = wait_for_subscribers(&pong_topic, 1, Duration::ZERO)
            && event_ports
                .as_ref()
                .is_none_or(|(_, _, svc)| wait_for_listeners(svc, 1, Duration::ZERO));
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
    pong_pub
        .update_connections()
        .map_err(|e| anyhow!("bench/pong: update_connections: {e:?}"))?;

    let idle_ns = idle_timeout.as_nanos().min(u64::MAX as u128) as u64;
    let mut last_ping_ns = now_ns();
    let mut wakes = 0u32;
    loop {
        // Drain: echo every ping, stop on the stop message.
        let mut got = false;
        while let Some(s) = ping_sub
            .receive()
            .map_err(|e| anyhow!("bench/ping: receive: {e:?}"))?
        {
            let ping = *s.payload();
            drop(s);
            if ping.header.tick == STOP_TICK {
                return Ok(());
            }
            pong_pub
                .send_copy(ping)
                .map_err(|e| anyhow!("bench/pong: send: {e:?}"))?;
            if let Some((_, notifier, _)) = &event_ports {
                notifier
                    .notify()
                    .map_err(|e| anyhow!("bench/pong: notify: {e:?}"))?;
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

/// `"rig_lockstep"` / `"rig_lockstep_spin"` of the bench report.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LockstepBench {
    /// Plant ticks of the lockstep run.
    pub ticks: u64,
    /// Wall time of those ticks [s].
    pub wall_s: f64,
    /// `wall_s / ticks` [µs].
    pub per_tick_us: f64,
    /// `ticks / wall_s`.
    #[serde(default)]
    pub ticks_per_s: f64,
    /// Simulated time over wall time (1 tick = 1 ms simulated).
    #[serde(default)]
    pub realtime_factor: f64,
    /// `per_tick_us / ` the *mean* event-driven round trip of the same run
    /// (SPEC §12 target ≤ 1.3); `null` if the round trip was not measured.
    pub ratio_to_event_roundtrip: Option<f64>,
    /// `per_tick_us / ` the mean busy-polling round trip of the same run.
    #[serde(default)]
    pub ratio_to_spin_roundtrip: Option<f64>,
}

impl LockstepBench {
    /// Computes `per_tick_us` and the ratio to `event`'s mean round trip.
    pub fn new(ticks: u64, wall_s: f64, event: Option<&RoundTripResult>) -> Self {
        let per_tick_us = if ticks == 0 {
            0.0
        } else {
            wall_s * 1e6 / ticks as f64
        };
        let ratio_to_event_roundtrip = event.and_then(|e| ratio(per_tick_us, e.mean));
        let ticks_per_s = if wall_s > 0.0 {
            ticks as f64 / wall_s
        } else {
            0.0
        };
        Self {
            ticks,
            wall_s,
            per_tick_us,
            ticks_per_s,
            realtime_factor: ticks_per_s * BARE_LOOP_PERIOD_NS as f64 * 1e-9,
            ratio_to_event_roundtrip,
            ratio_to_spin_roundtrip: None,
        }
    }

    /// Adds the ratio to `spin`'s mean round trip.
    pub fn with_spin(mut self, spin: Option<&RoundTripResult>) -> Self {
        self.ratio_to_spin_roundtrip = spin
            .filter(|s| s.round_trips > 0)
            .and_then(|s| ratio(self.per_tick_us, s.mean));
        self
    }
}

/// The `rig bench --json` document (SPEC §13, issue 13):
///
/// ```json
/// {"bare_loop": {"cycles":..,"deadline_misses":..,"max_consecutive_misses":..,
///                "wake_late_us":{..},"rt":{..},"histogram_us":[[µs,n],..]},
///  "cyclictest": {"command":..,"cycles":..,"wake_late_us":{..},"histogram_us":[..],..} | null,
///  "cyclictest_note": "not installed (...)" | null,
///  "ipc_roundtrip_us": {"event":{..},"spin":{..}},
///  "rig_realtime": { the "timing" object of summary.json } | null,
///  "rig_realtime_rt": { the "rt" object of summary.json: requested vs obtained per process } | null,
///  "histograms_us": {"plant":[[µs,n],..],"actuator":..,"controller":..},
///  "rig_lockstep": {"ticks":..,"wall_s":..,"per_tick_us":..,"ticks_per_s":..,
///                   "ratio_to_event_roundtrip":..,..} | null,
///  "rig_lockstep_spin": { same, lockstep_wait = "spin" } | null,
///  "ratios": {..}}
/// ```
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BenchReport {
    /// The OS floor: [`bare_loop`] (a superset of SPEC's `{cycles,
    /// deadline_misses, wake_late_us}`).
    pub bare_loop: BareLoopResult,
    /// The real cyclictest at the same priority, when installed.
    pub cyclictest: Option<CyclictestResult>,
    /// Why `cyclictest` is null.
    pub cyclictest_note: Option<String>,
    /// The raw iceoryx2 round trips ([`ipc_roundtrip`]).
    pub ipc_roundtrip_us: IpcRoundTrips,
    /// Filled by the caller from a full realtime rig run: the `"timing"` object
    /// of that run's summary.json (`{"plant":{..},"actuator":{..},
    /// "controller":{..},"e2e_latency_us":{..}}`), kept as JSON so this module
    /// does not depend on the summary types. `null` when not run.
    pub rig_realtime: Option<serde_json::Value>,
    /// The `"rt"` object of that run's summary.json (layout requested and
    /// obtained per process).
    pub rig_realtime_rt: Option<serde_json::Value>,
    /// Wake-up lateness of each realtime rig process in 1 µs buckets (from
    /// its per-cycle wake log).
    pub histograms_us: std::collections::BTreeMap<String, HistogramUs>,
    /// Filled by the caller from a full lockstep rig run ([`LockstepBench::new`]).
    /// `null` when not run.
    pub rig_lockstep: Option<LockstepBench>,
    /// The same with `lockstep_wait = "spin"`.
    pub rig_lockstep_spin: Option<LockstepBench>,
}

impl BenchReport {
    /// A report with the measurements of this module; the rig parts empty.
    pub fn new(
        bare_loop: BareLoopResult,
        event: Option<RoundTripResult>,
        spin: Option<RoundTripResult>,
    ) -> Self {
        Self {
            bare_loop,
            cyclictest: None,
            cyclictest_note: None,
            ipc_roundtrip_us: IpcRoundTrips { event, spin },
            rig_realtime: None,
            rig_realtime_rt: None,
            histograms_us: Default::default(),
            rig_lockstep: None,
            rig_lockstep_spin: None,
        }
    }

    /// The report as JSON, with `"ratios"` added.
    pub fn to_json(&self) -> serde_json::Result<String> {
        let mut v = serde_json::to_value(self)?;
        v["ratios"] = serde_json::to_value(self.ratios())?;
        serde_json::to_string_pretty(&v)
    }

    /// Wake-up lateness of one process of `rig_realtime` (`"plant"`, ...).
    pub fn realtime_wake_late_us(&self, process: &str) -> Option<Percentiles> {
        let v = self
            .rig_realtime
            .as_ref()?
            .get(process)?
            .get("wake_late_us")?;
        serde_json::from_value(v.clone()).ok()
    }

    /// Deadline misses per 10 000 deadlines of one realtime rig process.
    pub fn realtime_misses_per_10k(&self, process: &str) -> Option<f64> {
        let p = self.rig_realtime.as_ref()?.get(process)?;
        let cycles = p.get("cycles")?.as_f64()?;
        let misses = p.get("deadline_misses")?.as_f64()?;
        (cycles + misses > 0.0).then(|| misses * 10_000.0 / (cycles + misses))
    }

    /// The ratios of SPEC §12 and issue 13, computed from what is present.
    pub fn ratios(&self) -> BenchRatios {
        let bare_p99 = (self.bare_loop.cycles > 0).then_some(self.bare_loop.wake_late_us.p99);
        let ct_p99 = self
            .cyclictest
            .as_ref()
            .filter(|c| c.cycles > 0)
            .map(|c| c.wake_late_us.p99);
        let p99 = |p: &str| self.realtime_wake_late_us(p).map(|x| x.p99);
        let event = self
            .ipc_roundtrip_us
            .event
            .as_ref()
            .filter(|e| e.round_trips > 0);
        let per_tick = self
            .rig_lockstep
            .filter(|l| l.ticks > 0)
            .map(|l| l.per_tick_us);
        let bare_misses = {
            let n = self.bare_loop.cycles + self.bare_loop.deadline_misses;
            (n > 0).then(|| self.bare_loop.deadline_misses as f64 * 10_000.0 / n as f64)
        };
        let div = |a: Option<f64>, b: Option<f64>| a.zip(b).and_then(|(a, b)| ratio(a, b));
        let spin = self.rig_lockstep_spin.filter(|l| l.ticks > 0);
        BenchRatios {
            realtime_plant_wake_p99_to_bare_p99: div(p99("plant"), bare_p99),
            realtime_actuator_wake_p99_to_bare_p99: div(p99("actuator"), bare_p99),
            realtime_controller_wake_p99_to_bare_p99: div(p99("controller"), bare_p99),
            realtime_plant_wake_p99_to_cyclictest_p99: div(p99("plant"), ct_p99),
            bare_wake_p99_to_cyclictest_p99: div(bare_p99, ct_p99),
            lockstep_per_tick_to_event_mean: per_tick
                .zip(event)
                .and_then(|(t, e)| ratio(t, e.mean)),
            lockstep_per_tick_to_event_p50: per_tick
                .zip(event)
                .and_then(|(t, e)| ratio(t, e.latency.p50)),
            realtime_plant_misses_per_10k: self.realtime_misses_per_10k("plant"),
            realtime_actuator_misses_per_10k: self.realtime_misses_per_10k("actuator"),
            realtime_controller_misses_per_10k: self.realtime_misses_per_10k("controller"),
            bare_loop_misses_per_10k: bare_misses,
            realtime_plant_misses_to_bare: div(self.realtime_misses_per_10k("plant"), bare_misses),
            realtime_actuator_misses_to_bare: div(
                self.realtime_misses_per_10k("actuator"),
                bare_misses,
            ),
            realtime_controller_misses_to_bare: div(
                self.realtime_misses_per_10k("controller"),
                bare_misses,
            ),
            e2e_latency_p50_us: self
                .rig_realtime
                .as_ref()
                .and_then(|v| v.get("e2e_latency_us")?.get("p50")?.as_f64()),
            lockstep_spin_per_tick_to_spin_roundtrip_mean: spin
                .and_then(|l| l.ratio_to_spin_roundtrip),
            lockstep_spin_speedup_over_event: spin
                .zip(per_tick)
                .and_then(|(s, e)| ratio(e, s.per_tick_us)),
            lockstep_spin_realtime_factor: spin.map(|l| l.realtime_factor),
        }
    }
}

/// The ratios [`render_table`] prints (`None` where a part is missing or a
/// denominator is 0). Wake ratios compare p99 wake-up lateness; miss ratios
/// compare misses per 10 000 deadlines, with the bare loop's as the floor.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct BenchRatios {
    /// Realtime plant wake-up lateness p99 / bare loop p99 (issue 13 goal ≤ 1.2).
    pub realtime_plant_wake_p99_to_bare_p99: Option<f64>,
    pub realtime_actuator_wake_p99_to_bare_p99: Option<f64>,
    pub realtime_controller_wake_p99_to_bare_p99: Option<f64>,
    /// Realtime plant wake p99 / cyclictest p99 at the same priority.
    pub realtime_plant_wake_p99_to_cyclictest_p99: Option<f64>,
    /// Our bare loop's p99 / cyclictest's: is the floor loop itself as good as cyclictest?
    pub bare_wake_p99_to_cyclictest_p99: Option<f64>,
    /// Lockstep cost per tick / mean event round trip (target ≤ 1.3).
    pub lockstep_per_tick_to_event_mean: Option<f64>,
    /// Lockstep cost per tick / median event round trip.
    pub lockstep_per_tick_to_event_p50: Option<f64>,
    /// Realtime plant deadline misses per 10 000 deadlines.
    pub realtime_plant_misses_per_10k: Option<f64>,
    pub realtime_actuator_misses_per_10k: Option<f64>,
    pub realtime_controller_misses_per_10k: Option<f64>,
    /// Bare loop deadline misses per 10 000 deadlines (the floor).
    pub bare_loop_misses_per_10k: Option<f64>,
    /// Plant misses per 10k / the bare loop's (issue 13 goal ≤ 1.2).
    pub realtime_plant_misses_to_bare: Option<f64>,
    pub realtime_actuator_misses_to_bare: Option<f64>,
    pub realtime_controller_misses_to_bare: Option<f64>,
    /// Sensor → actuation latency p50 of the realtime rig [µs] (goal ≤ 1200).
    pub e2e_latency_p50_us: Option<f64>,
    /// Spin lockstep per tick / mean busy-polling round trip.
    pub lockstep_spin_per_tick_to_spin_roundtrip_mean: Option<f64>,
    /// Event lockstep per tick / spin lockstep per tick.
    pub lockstep_spin_speedup_over_event: Option<f64>,
    /// Spin lockstep: simulated / wall time (goal ≥ 50).
    pub lockstep_spin_realtime_factor: Option<f64>,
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
/// followed by the ratios against the SPEC §12 / issue 13 goals. Missing
/// parts show "—".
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
    match &r.cyclictest {
        Some(c) => rows.push(Row {
            label: "cyclictest 1 kHz (misses: ≥ 1 ms late)".into(),
            n: Some(c.cycles),
            p: Some(c.wake_late_us),
            mean: Some(c.avg_us),
            misses: Some(c.late_by_a_period),
        }),
        None => rows.push(Row {
            label: format!(
                "cyclictest ({})",
                r.cyclictest_note.as_deref().unwrap_or("not run")
            ),
            n: None,
            p: None,
            mean: None,
            misses: None,
        }),
    }
    for (label, rt) in [
        ("iceoryx2 round trip, event", &r.ipc_roundtrip_us.event),
        ("iceoryx2 round trip, spin", &r.ipc_roundtrip_us.spin),
    ] {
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
            if let Some(e2e) = v
                .get("e2e_latency_us")
                .and_then(|x| serde_json::from_value::<Percentiles>(x.clone()).ok())
            {
                rows.push(Row {
                    label: "rig realtime, end-to-end latency".into(),
                    n: None,
                    p: Some(e2e),
                    mean: None,
                    misses: None,
                });
            }
        }
        None => rows.push(Row {
            label: "rig realtime (not run)".into(),
            n: None,
            p: None,
            mean: None,
            misses: None,
        }),
    }
    for (label, l) in [
        ("rig lockstep, cost per tick", &r.rig_lockstep),
        ("rig lockstep spin, cost per tick", &r.rig_lockstep_spin),
    ] {
        match l {
            Some(l) => rows.push(Row {
                label: label.into(),
                n: Some(l.ticks),
                p: None,
                mean: Some(l.per_tick_us),
                misses: None,
            }),
            None => rows.push(Row {
                label: format!("{} (not run)", label.trim_end_matches(", cost per tick")),
                n: None,
                p: None,
                mean: None,
                misses: None,
            }),
        }
    }

    let w = rows
        .iter()
        .map(|r| r.label.chars().count())
        .max()
        .unwrap_or(0)
        .max(20);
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
        let misses = row
            .misses
            .map(|m| m.to_string())
            .unwrap_or_else(|| "".into());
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
    let _ = writeln!(
        out,
        "ratios (same run)                                     value   goal"
    );
    let line = |out: &mut String, label: &str, v: Option<f64>, target: &str| {
        let _ = writeln!(out, "  {label:<50} {:>7}   {target}", fmt_opt(v));
    };
    line(
        &mut out,
        "rig realtime plant wake p99 / bare loop p99",
        q.realtime_plant_wake_p99_to_bare_p99,
        "≤ 1.2",
    );
    line(
        &mut out,
        "rig realtime actuator wake p99 / bare loop p99",
        q.realtime_actuator_wake_p99_to_bare_p99,
        "≤ 1.2",
    );
    line(
        &mut out,
        "rig realtime controller wake p99 / bare loop p99",
        q.realtime_controller_wake_p99_to_bare_p99,
        "≤ 1.2",
    );
    line(
        &mut out,
        "rig realtime plant wake p99 / cyclictest p99",
        q.realtime_plant_wake_p99_to_cyclictest_p99,
        "",
    );
    line(
        &mut out,
        "bare loop wake p99 / cyclictest p99",
        q.bare_wake_p99_to_cyclictest_p99,
        "",
    );
    line(
        &mut out,
        "rig realtime plant misses per 10 000 deadlines",
        q.realtime_plant_misses_per_10k,
        "",
    );
    line(
        &mut out,
        "rig realtime actuator misses per 10 000 deadlines",
        q.realtime_actuator_misses_per_10k,
        "",
    );
    line(
        &mut out,
        "rig realtime controller misses per 10 000 deadlines",
        q.realtime_controller_misses_per_10k,
        "",
    );
    line(
        &mut out,
        "bare loop misses per 10 000 deadlines (floor)",
        q.bare_loop_misses_per_10k,
        "",
    );
    line(
        &mut out,
        "plant misses / bare loop misses",
        q.realtime_plant_misses_to_bare,
        "≤ 1.2",
    );
    line(
        &mut out,
        "actuator misses / bare loop misses",
        q.realtime_actuator_misses_to_bare,
        "≤ 1.2",
    );
    line(
        &mut out,
        "controller misses / bare loop misses",
        q.realtime_controller_misses_to_bare,
        "≤ 1.2",
    );
    line(
        &mut out,
        "sensor → actuation latency p50 [µs]",
        q.e2e_latency_p50_us,
        "≤ 1200",
    );
    line(
        &mut out,
        "rig lockstep per tick / event round trip mean",
        q.lockstep_per_tick_to_event_mean,
        "≤ 1.3",
    );
    line(
        &mut out,
        "rig lockstep per tick / event round trip p50",
        q.lockstep_per_tick_to_event_p50,
        "",
    );
    line(
        &mut out,
        "lockstep spin per tick / spin round trip mean",
        q.lockstep_spin_per_tick_to_spin_roundtrip_mean,
        "",
    );
    line(
        &mut out,
        "lockstep spin speed-up over event",
        q.lockstep_spin_speedup_over_event,
        "",
    );
    line(
        &mut out,
        "lockstep spin, simulated / wall time",
        q.lockstep_spin_realtime_factor,
        "≥ 50",
    );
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
