//! The `viewer` process: subscribes to every topic of one rig instance and
//! logs what arrives to `trace.rrd` with a [`TraceWriter`].
//!
//! The viewer is not periodic and never on the critical path (spec §3): it
//! drains every subscriber, writes the valid samples, and sleeps briefly
//! ([`Options::poll`]) when there was little to do. Publishers never wait for
//! it (safe overflow, `DiscardData`), so in realtime a slow viewer loses the
//! oldest samples of a full buffer — it counts them from the gaps in
//! `header.tick` ([`TickGaps`]). In lockstep it loses nothing: it runs the
//! flow control of `hil_bus::services` (module docs, "Viewer flow control")
//! with a notifier on `lockstep/viewer_done` ([`AckCounter`]).
//!
//! Start-up order: node, trace file, (lockstep) notifier, subscribers, with
//! the `plant/state` subscriber created last — once a rig sees it connected,
//! every other port of the viewer exists too.
//!
//! The run ends on a `rig/control` stop for this session, on SIGINT/SIGTERM
//! ([`hil_bus::shutdown`]), when data stopped arriving for
//! [`Options::idle_timeout`] after it had started (the plant died), or when
//! the viewer was orphaned (its parent, the rig, is gone) and no data is
//! flowing. It then drains once more for stragglers, finishes the file
//! (footer) and writes the [`Status`] JSON.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::Context as _;
use hil_bus::services::{
    events, tick_event_id, topic, Bus, Data, EventNotifier, Topic, CONTROLLER_EVERY_TICKS,
    VIEWER_ACK_EVERY_TICKS,
};
use hil_bus::shutdown;
use hil_core::msg::{self, Validate};
use hil_core::per_topic::{EachSlot, PerTopic, TopicPayload};

use crate::streams::{timing_sender, DataStreams, Stream, Streams, TopicStats, BEHIND, MAX_DRAIN};
use crate::trace::{SampleCounts, TraceWriter};

/// How the rig runs; only lockstep changes what the viewer does (flow control).
pub use hil_core::run_mode::RunMode as Mode;

/// Everything [`run`] needs. [`Options::new`] sets the defaults.
#[derive(Debug, Clone)]
pub struct Options {
    /// Rig instance id (iceoryx2 namespace).
    pub instance: String,
    /// Session id; samples of other sessions are rejected.
    pub session: u64,
    /// The `.rrd` file to write (its folder is created if missing).
    pub out: PathBuf,
    pub mode: Mode,
    /// Where to write the [`Status`] JSON at the end, if anywhere.
    pub status: Option<PathBuf>,
    /// Rerun recording id; default: the session id in decimal.
    pub recording_id: Option<String>,
    /// Rerun recording name (see `trace::recording_name`).
    pub recording_name: Option<String>,
    /// End when no data arrived for this long after data had started. Default 5 s.
    pub idle_timeout: Duration,
    /// Sleep between drains when there was little to do. Default 0.5 ms.
    pub poll: Duration,
    /// Flush the trace at least this often (wall time). Default 1 s.
    pub flush_every: Duration,
    /// After the end was decided, keep draining until nothing arrived for
    /// this long (default 50 ms), at most [`Options::straggler_max`] (1 s).
    pub straggler_quiet: Duration,
    pub straggler_max: Duration,
    /// Plant ticks per ECU step (`controller.period_ms` / tick), for the
    /// controller streams' gap counting. Default 10 (100 Hz).
    pub controller_every_ticks: u64,
    /// Also stream the trace live to this Rerun viewer ([`crate::live`]).
    pub live: Option<String>,
    /// End the trace with Rerun's footer ([`crate::TraceOptions::footer`]).
    pub footer: bool,
    /// The paper figures' copies ([`crate::TraceOptions::figure_copies`]).
    pub figure_copies: bool,
}

impl Options {
    pub fn new(
        instance: impl Into<String>,
        session: u64,
        out: impl Into<PathBuf>,
        mode: Mode,
    ) -> Self {
        Self {
            instance: instance.into(),
            session,
            out: out.into(),
            mode,
            status: None,
            recording_id: None,
            recording_name: None,
            idle_timeout: Duration::from_secs(5),
            poll: Duration::from_micros(500),
            flush_every: Duration::from_secs(1),
            straggler_quiet: Duration::from_millis(50),
            straggler_max: Duration::from_secs(1),
            controller_every_ticks: CONTROLLER_EVERY_TICKS,
            live: None,
            footer: true,
            figure_copies: true,
        }
    }
}

// Drop counting and flow control: `counting.rs`, re-exported here.
pub use crate::counting::{AckCounter, SeqCount, TickGaps, TopicCount};

pub use hil_core::msg::HasHeader;

/// Why the run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum EndReason {
    /// `rig/control` stop for this session.
    Stop,
    /// SIGINT / SIGTERM (or [`shutdown::request`]).
    Signal,
    /// No data for [`Options::idle_timeout`] after data had started.
    Idle,
    /// The parent process (the rig) is gone and no data is flowing.
    Orphaned,
    /// Writing the trace failed.
    Error,
}

/// The `--status` JSON written at the end of the run.
///
/// Topic maps are keyed by service name (`plant/state`, `plant/sensors`,
/// `actuator/state`, `controller/command`, `controller/state`,
/// `timing/report`, `rig/control`).
/// Written by [`write_status`], read back (by the rig) with [`read_status`].
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Status {
    /// Plant-state rows written (one per plant tick) — `trace.samples`.
    pub samples: u64,
    /// Plant ticks missing from the trace — `trace.dropped`.
    pub dropped: u64,
    /// Rows written per message kind.
    pub counts: SampleCounts,
    /// Samples lost per data topic: numbered by the sender (`header.seq`)
    /// but never logged (= `topics.<topic>.dropped`).
    pub dropped_by_topic: BTreeMap<String, u64>,
    /// Per data topic: sent (as numbered by the sender, up to the newest
    /// sample seen), logged, dropped, sender restarts.
    pub topics: BTreeMap<String, TopicCount>,
    /// Samples rejected by validation (wrong session, NaN/Inf, out of range).
    pub rejected_by_topic: BTreeMap<String, u64>,
    /// Samples received (valid or not).
    pub received_by_topic: BTreeMap<String, u64>,
    /// Samples whose tick was not newer than the newest seen (logged anyway).
    pub late_by_topic: BTreeMap<String, u64>,
    /// Reason of the last rejection, for topics that had any.
    pub last_reject_by_topic: BTreeMap<String, String>,
    /// First and last plant tick received (`null` without plant data).
    pub first_tick: Option<u64>,
    pub last_tick: Option<u64>,
    pub mode: Mode,
    pub session: u64,
    /// Flow-control acks sent (lockstep; 0 in realtime).
    pub acks_sent: u64,
    pub end: EndReason,
    /// Wall time from start-up to the end of the run [s].
    pub wall_s: f64,
    /// What went wrong, if the run ended with an error.
    pub error: Option<String>,
    /// What the live viewer got (`--live`; absent otherwise).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub live: Option<crate::live::LiveStats>,
}

/// What one round of draining found.
#[derive(Debug, Default, Clone, Copy)]
struct Round {
    /// Data samples received (valid or not), all data topics.
    data: usize,
    /// Largest number taken from one subscriber.
    largest: usize,
    /// A stop for this session was received.
    stop: bool,
    /// The rig's common start, if a start message came (0: none).
    start_mono_ns: u64,
}

struct Viewer {
    session: u64,
    streams: Streams,
    writer: TraceWriter,
    acks: Option<(EventNotifier, AckCounter)>,
    ack_error_reported: bool,
}

impl Viewer {
    /// Drains every subscriber once, writes the valid samples, sends due acks.
    fn round(&mut self) -> anyhow::Result<Round> {
        let s = self.session;
        let st = &mut self.streams;
        let mut r = Round::default();
        let mut drained = DrainAll {
            session: s,
            round: &mut r,
            error: None,
        };
        st.data.for_each(&mut drained);
        if let Some(e) = drained.error {
            return Err(e);
        }
        let n = st.timing.drain(s)?;
        r.data += n;
        r.largest = r.largest.max(n);

        let mut written = WriteAll {
            writer: &mut self.writer,
            error: None,
        };
        st.data.for_each(&mut written);
        if let Some(e) = written.error {
            return Err(e.into());
        }
        for t in &st.timing.batch {
            self.writer.timing(t)?;
        }

        if let Some((notifier, counter)) = &mut self.acks {
            let logged = st.data.plant.stats.gaps.and_then(|g| g.last());
            let through = match (logged, st.data.plant.rejected_own_tick) {
                (Some(a), Some(b)) => Some(a.max(b)),
                (a, b) => a.or(b),
            };
            if let Some(tick) = through {
                for acked in counter.advance(tick) {
                    if let Err(e) = notifier.notify_with_custom_event_id(tick_event_id(acked)) {
                        if !self.ack_error_reported {
                            eprintln!("viewer: flow-control ack for tick {acked} failed: {e:?}");
                            self.ack_error_reported = true;
                        }
                    }
                }
            }
        }

        // rig control last: data published before a stop is already drained
        let cs = &mut st.control_stats;
        let mut taken = 0;
        while taken < MAX_DRAIN {
            let sample = match st.control.receive() {
                Ok(Some(s)) => s,
                Ok(None) => break,
                Err(e) => {
                    anyhow::bail!("receiving from \"{}\": {e:?}", topic::RigControl::SPEC.name)
                }
            };
            let c: msg::RigControl = *sample.payload();
            drop(sample);
            taken += 1;
            cs.received += 1;
            match c.validate(s) {
                Ok(()) => {
                    r.stop |= c.stop == 1;
                    r.start_mono_ns = r.start_mono_ns.max(c.start_mono_ns);
                }
                Err(reason) => {
                    cs.rejected += 1;
                    cs.last_reject = Some(reason);
                }
            }
        }
        // Blocks are sent later (full, or on flush): their clock rows count from it.
        self.writer.set_clock_origin(r.start_mono_ns);
        Ok(r)
    }

    fn topic_stats(&mut self) -> Vec<(&'static str, TopicStats)> {
        /// Each data topic's name and counters, in the streams' order.
        struct Stats(Vec<(&'static str, TopicStats)>);
        impl EachSlot<DataStreams> for Stats {
            fn slot<T: TopicPayload>(&mut self, s: &mut Stream<Data<T>>) {
                self.0.push((Data::<T>::SPEC.name, s.stats));
            }
        }
        let st = &mut self.streams;
        let mut stats = Stats(Vec::with_capacity(7));
        st.data.for_each(&mut stats);
        stats.0.extend([
            (topic::TimingReport::SPEC.name, st.timing.stats),
            (topic::RigControl::SPEC.name, st.control_stats),
        ]);
        stats.0
    }
}

/// Drains every data stream once, counting into the round; the first error stops it.
struct DrainAll<'a> {
    session: u64,
    round: &'a mut Round,
    error: Option<anyhow::Error>,
}
impl EachSlot<DataStreams> for DrainAll<'_> {
    fn slot<T: TopicPayload>(&mut self, s: &mut Stream<Data<T>>) {
        if self.error.is_some() {
            return;
        }
        match s.drain(self.session) {
            Ok(n) => {
                self.round.data += n;
                self.round.largest = self.round.largest.max(n);
            }
            Err(e) => self.error = Some(e),
        }
    }
}

/// Writes every data stream's batch, topic by topic (the logger's order:
/// plant state first); the first error stops it.
struct WriteAll<'a> {
    writer: &'a mut TraceWriter,
    error: Option<crate::error::TraceError>,
}
impl EachSlot<DataStreams> for WriteAll<'_> {
    fn slot<T: TopicPayload>(&mut self, s: &mut Stream<Data<T>>) {
        for v in &s.batch {
            if self.error.is_some() {
                return;
            }
            if let Err(e) = self.writer.message(&v.into_message()) {
                self.error = Some(e);
            }
        }
    }
}

/// Runs the viewer until the end of the run (see the module docs) and
/// returns its status (also written to [`Options::status`]).
///
/// Errors: the bus or the trace file could not be opened (nothing written),
/// or writing failed mid-run (then the file is finished as far as possible,
/// the status is still written with `end: "error"`, and the error returned).
pub fn run(opts: &Options) -> anyhow::Result<Status> {
    let t0 = Instant::now();
    shutdown::install().context("installing the SIGINT/SIGTERM handler")?;
    let bus = Bus::open(&opts.instance, "viewer")
        .with_context(|| format!("cannot open the bus of instance \"{}\"", opts.instance))?;
    let writer = create_trace(opts)?;
    let mut viewer = Viewer::open(&bus, opts, writer)?;

    let parent = std::os::unix::process::parent_id();
    let (end, error) = match main_loop(&mut viewer, opts, parent) {
        Ok(end) => (end, None),
        Err(e) => (EndReason::Error, Some(e)),
    };

    let stats = viewer.topic_stats();
    let acks_sent = viewer.acks.as_ref().map_or(0, |(_, c)| c.sent());
    let (counts, live, error) = finish_trace(viewer.writer, error);
    let end = if error.is_some() {
        EndReason::Error
    } else {
        end
    };

    let mut status = build_status(
        opts,
        &stats,
        counts,
        acks_sent,
        end,
        t0.elapsed(),
        error.as_ref(),
    );
    status.live = live;
    if let Some(path) = &opts.status {
        write_status(path, &status)?;
    }
    match error {
        Some(e) => Err(e),
        None => Ok(status),
    }
}

/// The trace file (its folder created if missing), named after the
/// session unless a recording id is given.
fn create_trace(opts: &Options) -> anyhow::Result<TraceWriter> {
    if let Some(dir) = opts.out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let recording_id = opts
        .recording_id
        .clone()
        .unwrap_or_else(|| opts.session.to_string());
    Ok(TraceWriter::with_options(
        &opts.out,
        &recording_id,
        crate::trace::TraceOptions {
            recording_name: opts.recording_name.clone(),
            live: opts.live.clone(),
            footer: opts.footer,
            figure_copies: opts.figure_copies,
            ..Default::default()
        },
    )?)
}

impl Viewer {
    /// The viewer's ports on `bus`, writing to `writer`: notifier before
    /// the subscribers, plant/state subscriber last (module docs).
    fn open(bus: &Bus, opts: &Options, writer: TraceWriter) -> anyhow::Result<Viewer> {
        let acks = match opts.mode {
            Mode::Lockstep => Some((
                bus.notifier(&events::VIEWER_DONE)?,
                AckCounter::new(VIEWER_ACK_EVERY_TICKS),
            )),
            // The CLI refuses inprocess (no processes, no viewer process).
            Mode::Realtime | Mode::Inprocess => None,
        };
        let control = bus.subscriber::<topic::RigControl>()?;
        let timing = Stream::with_senders(bus, None, timing_sender)?;
        let controller = Stream::new(bus, Some(opts.controller_every_ticks))?;
        let command = Stream::new(bus, Some(opts.controller_every_ticks))?;
        let actuator = Stream::new(bus, Some(1))?;
        let sensors = Stream::new(bus, Some(1))?;
        let plant = Stream::new(bus, Some(1))?;
        let streams = Streams {
            data: PerTopic {
                plant,
                sensors,
                actuator,
                command,
                controller,
            },
            timing,
            control,
            control_stats: TopicStats::new(None),
        };
        Ok(Viewer {
            session: opts.session,
            streams,
            writer,
            acks,
            ack_error_reported: false,
        })
    }
}

/// Finishes the file, then the live stream: the rows written, what the
/// live viewer got, and the run's `error` (a failed finish added to it).
fn finish_trace(
    mut writer: TraceWriter,
    error: Option<anyhow::Error>,
) -> (
    SampleCounts,
    Option<crate::live::LiveStats>,
    Option<anyhow::Error>,
) {
    let samples = writer.samples();
    let live_handle = writer.take_live();
    let finished = writer.finish();
    // After the file is complete; bounded (a viewer that stalls costs at most this).
    let live = live_handle.map(|h| h.finish(crate::live::FINISH_TIMEOUT));
    let (counts, error) = match (finished, error) {
        (Ok(c), e) => (c, e),
        (Err(fe), None) => (
            SampleCounts {
                plant: samples,
                ..SampleCounts::default()
            },
            Some(anyhow::Error::new(fe)),
        ),
        (Err(fe), Some(e)) => (
            SampleCounts {
                plant: samples,
                ..SampleCounts::default()
            },
            Some(anyhow::anyhow!(
                "{e:#}; finishing the trace also failed: {fe:#}"
            )),
        ),
    };
    (counts, live, error)
}

fn main_loop(v: &mut Viewer, opts: &Options, parent: u32) -> anyhow::Result<EndReason> {
    let mut last_flush = Instant::now();
    let mut last_data: Option<Instant> = None;
    let mut last_parent_check = Instant::now();
    let end = loop {
        let r = v.round()?;
        let now = Instant::now();
        if r.data > 0 {
            last_data = Some(now);
        }
        if r.stop {
            break EndReason::Stop;
        }
        if shutdown::requested() {
            break EndReason::Signal;
        }
        if last_data.is_some_and(|t| now.duration_since(t) >= opts.idle_timeout) {
            break EndReason::Idle;
        }
        if now.duration_since(last_parent_check) >= Duration::from_millis(100) {
            last_parent_check = now;
            let flowing =
                last_data.is_some_and(|t| now.duration_since(t) < Duration::from_millis(500));
            if std::os::unix::process::parent_id() != parent && !flowing {
                break EndReason::Orphaned;
            }
        }
        if now.duration_since(last_flush) >= opts.flush_every {
            v.writer.flush()?;
            last_flush = Instant::now();
        }
        if r.largest < BEHIND {
            std::thread::sleep(opts.poll);
        }
    };

    // Stragglers: keep draining until quiet (or the cap).
    let t_end = Instant::now();
    let mut quiet_since = t_end;
    loop {
        let r = v.round()?;
        let now = Instant::now();
        if r.data > 0 {
            quiet_since = now;
        }
        if now.duration_since(quiet_since) >= opts.straggler_quiet
            || now.duration_since(t_end) >= opts.straggler_max
        {
            break;
        }
        if r.largest < BEHIND {
            std::thread::sleep(opts.poll);
        }
    }
    Ok(end)
}

fn build_status(
    opts: &Options,
    stats: &[(&'static str, TopicStats)],
    counts: SampleCounts,
    acks_sent: u64,
    end: EndReason,
    wall: Duration,
    error: Option<&anyhow::Error>,
) -> Status {
    let plant_gaps = stats
        .iter()
        .find(|(name, _)| *name == topic::PlantState::SPEC.name)
        .and_then(|(_, s)| s.gaps);
    let mut status = Status {
        samples: counts.plant,
        dropped: plant_gaps.map_or(0, |g| g.missing()),
        counts,
        dropped_by_topic: BTreeMap::new(),
        topics: BTreeMap::new(),
        rejected_by_topic: BTreeMap::new(),
        received_by_topic: BTreeMap::new(),
        late_by_topic: BTreeMap::new(),
        last_reject_by_topic: BTreeMap::new(),
        first_tick: plant_gaps.and_then(|g| g.first()),
        last_tick: plant_gaps.and_then(|g| g.last()),
        mode: opts.mode,
        session: opts.session,
        acks_sent,
        end,
        wall_s: wall.as_secs_f64(),
        error: error.map(|e| format!("{e:#}")),
        live: None,
    };
    for (name, s) in stats {
        status
            .rejected_by_topic
            .insert(name.to_string(), s.rejected);
        status
            .received_by_topic
            .insert(name.to_string(), s.received);
        if let Some(g) = s.gaps {
            status.late_by_topic.insert(name.to_string(), g.late());
        }
        if *name != topic::RigControl::SPEC.name {
            let c = s.count();
            status.dropped_by_topic.insert(name.to_string(), c.dropped);
            status.topics.insert(name.to_string(), c);
        }
        if let Some(r) = s.last_reject {
            status
                .last_reject_by_topic
                .insert(name.to_string(), r.to_string());
        }
    }
    status
}

/// Writes the status JSON atomically (temporary file + rename), so a reader
/// never sees half a file.
pub fn write_status(path: &Path, status: &Status) -> anyhow::Result<()> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let mut json = serde_json::to_string_pretty(status).context("serialising the viewer status")?;
    json.push('\n');
    hil_bus::files::write_atomic(path, json.as_bytes())?;
    Ok(())
}

/// Reads back what [`write_status`] wrote; the error names the file (a
/// missing file is [`ReadError::Io`] with `NotFound`).
pub fn read_status(path: &Path) -> Result<Status, hil_bus::files::ReadError> {
    use hil_bus::files::ReadError;
    let text = std::fs::read_to_string(path).map_err(|e| ReadError::io(path, e))?;
    serde_json::from_str(&text).map_err(|e| ReadError::parse(path, e))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// viewer.json reads back through [`Status`] as it was written (the
    /// rig's `summary.trace` counts come from it).
    #[test]
    fn the_status_reads_back_as_written() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("viewer.json");
        let mut plant = TopicStats::new(Some(1));
        for seq in [0, 1, 3] {
            plant.seq[0].observe(seq);
        }
        plant.received = 3;
        let stats = [(topic::PlantState::SPEC.name, plant)];
        let opts = Options::new("rig0", 7, dir.path().join("trace.rrd"), Mode::Lockstep);
        let status = build_status(
            &opts,
            &stats,
            SampleCounts::default(),
            2,
            EndReason::Stop,
            Duration::from_millis(1500),
            None,
        );
        write_status(&path, &status).unwrap();
        let back = read_status(&path).unwrap();
        assert_eq!(back, status);
        assert_eq!(back.topics[topic::PlantState::SPEC.name].dropped, 1);
        std::fs::write(&path, "{\"samples\": -1}").unwrap();
        let e = read_status(&path).unwrap_err().to_string();
        assert!(
            e.starts_with(&format!("{}: not valid", path.display())),
            "{e}"
        );
    }

    #[test]
    fn gaps_count_missing_ticks_including_the_start() {
        let mut g = TickGaps::new(1);
        assert_eq!((g.first(), g.last(), g.missing()), (None, None, 0));
        for t in (0..100).chain(110..200) {
            g.observe(t);
        }
        assert_eq!(g.missing(), 10);
        assert_eq!((g.first(), g.last()), (Some(0), Some(199)));

        let mut g = TickGaps::new(1);
        for t in 5..10 {
            g.observe(t);
        }
        assert_eq!(g.missing(), 5, "ticks 0..5 lost at the start");

        let mut g = TickGaps::new(1);
        g.observe(3);
        g.observe(4);
        g.observe(4); // duplicate
        g.observe(2); // late
        assert_eq!((g.missing(), g.late(), g.last()), (3, 2, Some(4)));
    }

    #[test]
    fn gaps_of_a_100_hz_stream_count_samples() {
        let mut g = TickGaps::new(CONTROLLER_EVERY_TICKS);
        for t in (0..1000).step_by(10).filter(|t| !(300..350).contains(t)) {
            g.observe(t);
        }
        assert_eq!(g.missing(), 5);
        let mut g = TickGaps::new(10);
        g.observe(20);
        g.observe(25); // off the grid: no gap, no underflow
        g.observe(40);
        assert_eq!(g.missing(), 2);
    }

    #[test]
    fn seq_counts_what_the_sender_numbered_whatever_the_tick() {
        // A realtime actuator: several cycles stamped with the same plant
        // tick are distinct samples; a gap in the numbering is a loss.
        let mut c = SeqCount::default();
        for seq in (0..100).filter(|s| !(40..43).contains(s)) {
            c.observe(seq);
        }
        assert_eq!(
            (c.sent(), c.logged(), c.missing(), c.restarts()),
            (100, 97, 3, 0)
        );
        // Lost at the start of the run count too.
        let mut c = SeqCount::default();
        c.observe(5);
        assert_eq!((c.sent(), c.missing()), (6, 5));
        // A restarted sender numbers from 0 again: a new epoch, nothing lost.
        let mut c = SeqCount::default();
        (0..50).chain(0..30).for_each(|s| c.observe(s));
        assert_eq!(
            (c.sent(), c.logged(), c.missing(), c.restarts()),
            (80, 80, 0, 1)
        );
    }

    #[test]
    fn acks_one_per_positive_multiple() {
        let mut a = AckCounter::new(512);
        let mut acked = Vec::new();
        for t in 0..3000 {
            acked.extend(a.advance(t));
        }
        assert_eq!(acked, vec![512, 1024, 1536, 2048, 2560]);
        assert_eq!(a.sent(), 5);
        assert_eq!(a.advance(2999).count(), 0, "no ack twice");
        assert_eq!(a.advance(100).count(), 0, "older ticks ack nothing");
    }

    #[test]
    fn acks_catch_up_over_a_missing_multiple() {
        let mut a = AckCounter::new(512);
        assert_eq!(a.advance(511).collect::<Vec<_>>(), Vec::<u64>::new());
        assert_eq!(a.advance(1030).collect::<Vec<_>>(), vec![512, 1024]);
        assert_eq!(a.advance(1536).collect::<Vec<_>>(), vec![1536]);
    }
}
