//! Writing the run's `trace.rrd`: every bus signal on a `sim_time` timeline.
//!
//! Layout of the file (what [`crate::rrd::read_trace`] and the `rerun` CLI see):
//! - one entity per signal group of the schema ([`hil_core::signals`]), each holding *several* scalar
//!   series: one `Scalars` column whose row is `[value of series 0, series 1, …]`;
//! - series names, with their unit, logged once per entity as a static
//!   `SeriesLines` (or `SeriesPoints` for the overrun markers), e.g.
//!   `"vehicle_accel [m/s²]"`;
//! - two timelines on every row: `sim_time`, a duration in integer
//!   nanoseconds (float seconds would put the 1 kHz and 100 Hz samples of the
//!   same instant on different timestamps), and `tick`, the plant tick as a
//!   sequence. Both come from the message [`Header`], never from a clock, so a
//!   lockstep run and the in-process run of the same scenario write the same
//!   data. The SDK's wall-clock `log_time` timeline is disabled.
//! - per process, two more timelines on that process's rows (plant: the
//!   plant entities and `/sensors`; actuator; controller: `/command`,
//!   `/controller`): `<process>_cycle`, its own count of the messages it sent
//!   on that topic (`header.seq`; a step back is a restart), and
//!   `<process>_clock`, its own CLOCK_MONOTONIC stamp (`header.sent_ns`)
//!   since the rig's common start ([`TraceWriter::set_clock_origin`]; absent
//!   when no origin is known, e.g. in-process). A realtime actuator runs on
//!   its own tick, so nothing collides on any timeline.
//! - the bus bookkeeping (`seq`, `sent`, the consumption map) under `/bus/…`
//!   ([`signals::bus_groups`]), on the same rows as the signals.
//! - with the blueprint on: copies of the series each paper figure plots,
//!   `/figures/<figure>/<group>` on `sim_time` and `tick` (why:
//!   [`crate::blueprint`]; [`crate::read_trace`] leaves them out), and the
//!   blueprint itself, sent twice: at the start, and by
//!   [`TraceWriter::finish`] with the figures opening on the run's event.
//!
//! Why columns in blocks: one `send_columns` call makes one chunk, so rows are
//! buffered per group in buffers allocated once up front and sent every
//! [`TraceOptions::block_rows`] rows (and on [`TraceWriter::flush`]). Row-wise
//! `log` would cost a chunk of bookkeeping per value at 1 kHz.
//!
//! Durability: [`TraceWriter::flush`] sends the partial blocks and waits until
//! the file writer has handed everything to the OS, so a writer that is
//! SIGKILLed afterwards leaves a file readable up to that flush (without the
//! footer, which only [`TraceWriter::finish`] / drop writes). Call it at least
//! once per second.

use std::path::{Path, PathBuf};

use crate::blueprint::{self, Span};
use crate::error::TraceError;
use crate::event::{event_window_ns, EventDetector};
use hil_core::msg::{
    ActuatorState, ClutchCommand, ControllerState, Header, PlantState, Sensors, TimingReport,
};
use hil_core::signals::{self, timeline, AnyGroup, Group, MAX_SIGNALS};
use hil_core::topology::TaskId;
use rerun::components::Color;
use rerun::{EntityPath, RecordingStream, RecordingStreamBuilder, Scalars, SeriesLines};

mod block;
mod figures;
use block::{Block, Own, Style, ACTUATOR_OWN, CONTROLLER_OWN, PLANT_OWN};
use figures::{copy_to_figures, Extent, FigurePart, FIGURE_COLOURS};

pub use crate::blueprint::APP_ID;
/// The simulated-time and plant-tick timelines (named in the schema).
pub use hil_core::signals::timeline::{SIM_TIME, TICK};
/// Rows buffered per entity before a block is sent: 1 s of 1 kHz data, the
/// logger's flush period (so a block is never held longer than a flush
/// would keep it). Most of the file writer's work is per chunk: 1000 rows
/// took 40 % less of its CPU than 250 in a lockstep tip-in (PERFORMANCE.md,
/// "Lockstep at the transport's limit"), and the viewer compacts chunks up
/// to 4096 rows on load anyway.
pub const DEFAULT_BLOCK_ROWS: usize = 1000;

pub use hil_core::signals::strip_unit;

/// Entity of a process's timing statistics, e.g. `/timing/plant`.
pub fn timing_entity(process: TaskId) -> String {
    signals::timing_entity(process.name())
}

/// Entity of a process's deadline-miss markers, e.g. `/timing/overruns/plant`.
pub fn overrun_entity(process: TaskId) -> String {
    signals::overrun_entity(process.name())
}

/// Name used in entity paths for the process of a [`TimingReport`].
fn process_name(process: u32) -> String {
    TaskId::from_u32(process).map_or_else(|| format!("process{process}"), |p| p.name().to_owned())
}

/// Options of a [`TraceWriter`].
#[derive(Debug, Clone)]
pub struct TraceOptions {
    /// Rows buffered per entity before a block (one chunk) is sent.
    pub block_rows: usize,
    /// Embed [`default_blueprint`] (paper-figure layout) in the file.
    pub blueprint: bool,
    /// The name the Rerun viewer shows (`scenario / controller / mode /
    /// time`, see [`recording_name`]); none: Rerun shows `<unknown>`.
    pub recording_name: Option<String>,
    /// Also stream everything to this Rerun viewer over gRPC
    /// ([`crate::live`]: `rerun+http://HOST:PORT/proxy` or `HOST:PORT`).
    pub live: Option<String>,
    /// End the file with Rerun's footer: a manifest of every chunk, for
    /// random access. Rerun's encoder keeps that manifest in memory until
    /// the file is closed (~0.5 kB per chunk: +100 MB over an hour's run),
    /// so long runs go without ([`footer_for`]); every reader here, and the
    /// Rerun viewer, reads the file without it (`rerun rrd optimize` adds
    /// one afterwards).
    pub footer: bool,
    /// With the blueprint: write the paper figures' own copies of their
    /// series (`/figures/...`, legends with just the figure's curves).
    /// Without them the figure panels plot their groups' entities, and the
    /// trace is about half the size (`[trace] figure_copies`).
    pub figure_copies: bool,
}

/// Runs longer than this [s] are written without the footer
/// ([`TraceOptions::footer`]): up to it the manifest costs at most ~15 MB.
pub const FOOTER_UP_TO_S: f64 = 600.0;

/// The recording property (`/__properties/clutch_hil_finished`) a writer
/// without the footer logs at [`TraceWriter::finish`], so readers can tell
/// a finished file from one whose writer stopped mid-write.
pub const FINISHED_PROPERTY: &str = "clutch_hil_finished";

/// Whether a run of `duration_s` gets the footer.
pub fn footer_for(duration_s: f64) -> bool {
    duration_s <= FOOTER_UP_TO_S
}

/// The name of a run's recording: `scenario / controller / mode / time`.
pub fn recording_name(scenario: &str, controller: &str, mode: &str, time: &str) -> String {
    format!("{scenario} / {controller} / {mode} / {time}")
}

impl Default for TraceOptions {
    fn default() -> Self {
        Self {
            block_rows: DEFAULT_BLOCK_ROWS,
            blueprint: true,
            recording_name: None,
            live: None,
            footer: true,
            figure_copies: true,
        }
    }
}

/// Rows written per message kind (rows handed to the writer, sent or buffered).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct SampleCounts {
    /// [`PlantState`] rows: one per plant tick.
    pub plant: u64,
    pub sensors: u64,
    pub actuator: u64,
    pub controller: u64,
    pub command: u64,
    /// [`TimingReport`] rows, all processes.
    pub timing: u64,
    /// Deadline-miss markers, all processes.
    pub overruns: u64,
}

/// Writes a clutch-hil trace to an `.rrd` file. See the [module docs](self).
///
/// Methods take `&mut self`: one writer, fed by the viewer's receive loop.
pub struct TraceWriter {
    path: PathBuf,
    block_rows: usize,
    /// One per entity of [`signals::PLANT`], in that order.
    plant: Vec<Block>,
    sensors: Block,
    actuator: Block,
    controller: Block,
    command: Block,
    /// The bus bookkeeping ([`signals::bus_groups`]), in that order.
    bus: [Block; 5],
    /// `(sent_ns, seq)` of the commands whose `/controller` row is still to
    /// come: a controller state goes on `controller_cycle` at its command's seq.
    pending_cycles: std::collections::VecDeque<(u64, u32)>,
    /// The rig's common start [CLOCK_MONOTONIC ns] (`<process>_clock` origin).
    clock_origin_ns: Option<u64>,
    /// Per process, created on its first report (low rate).
    timing: Vec<(u32, Block)>,
    overruns: Vec<(TaskId, Block)>,
    /// The paper figures' copies of their series and their extents
    /// (empty without a blueprint).
    figure_parts: Vec<FigurePart>,
    extents: Vec<Extent>,
    /// The driver's event, for the window the figures open on.
    event: EventDetector,
    blueprint: bool,
    /// The figures plot their copies ([`TraceOptions::figure_copies`]).
    figure_copies: bool,
    /// Rerun's footer at the end ([`TraceOptions::footer`]); without it,
    /// [`FINISHED_PROPERTY`] marks the finish.
    footer: bool,
    counts: SampleCounts,
    /// The live stream's end, if the run streams live ([`Self::take_live`]).
    live: Option<crate::live::LiveHandle>,
    /// Dropped last (fields drop in declaration order), after the blocks were
    /// sent by `Drop`; dropping it writes the footer.
    rec: RecordingStream,
}

impl TraceWriter {
    /// Creates (truncating) the `.rrd` file at `path` with default options.
    ///
    /// `recording_id` names the run (use the rig session id), so that several
    /// files of one run can be merged by the Rerun viewer.
    pub fn create(path: impl AsRef<Path>, recording_id: &str) -> Result<Self, TraceError> {
        Self::with_options(path, recording_id, TraceOptions::default())
    }

    /// Creates (truncating) the `.rrd` file at `path`.
    pub fn with_options(
        path: impl AsRef<Path>,
        recording_id: &str,
        options: TraceOptions,
    ) -> Result<Self, TraceError> {
        let path = path.as_ref().to_path_buf();
        if options.block_rows == 0 {
            return Err(TraceError::Options("block_rows must be at least 1"));
        }
        let (rec, live) = Self::open_recording(&path, recording_id, &options)?;
        // `log_static` would otherwise stamp wall-clock time; traces must be reproducible.
        rec.set_log_time_enabled(false);
        rec.set_log_tick_enabled(false);
        if options.blueprint {
            // The layout before the event is known; `finish` sends the final one.
            blueprint::send(&rec, &blueprint::trace_layout(None, options.figure_copies))?;
        }

        let n = options.block_rows;
        let (figure_parts, extents) = if options.blueprint && options.figure_copies {
            Self::figure_blocks(n)
        } else {
            (Vec::new(), Vec::new())
        };
        let block = |g: &dyn AnyGroup, own: Own| {
            Block::new(g.entity(), g.series_names(), Style::Lines, n).owned_by(own)
        };
        Ok(Self {
            path,
            block_rows: n,
            plant: signals::PLANT
                .iter()
                .map(|g| block(*g, PLANT_OWN))
                .collect(),
            sensors: block(&signals::SENSORS, PLANT_OWN),
            actuator: block(&signals::ACTUATOR, ACTUATOR_OWN),
            controller: block(&signals::CONTROLLER, CONTROLLER_OWN),
            command: block(&signals::COMMAND, CONTROLLER_OWN),
            bus: [
                block(&signals::PLANT_BUS, PLANT_OWN),
                block(&signals::SENSORS_BUS, PLANT_OWN),
                block(&signals::ACTUATOR_BUS, ACTUATOR_OWN),
                block(&signals::COMMAND_BUS, CONTROLLER_OWN),
                block(&signals::CONTROLLER_BUS, CONTROLLER_OWN),
            ],
            pending_cycles: std::collections::VecDeque::new(),
            clock_origin_ns: None,
            timing: Vec::new(),
            overruns: Vec::new(),
            figure_parts,
            extents,
            event: EventDetector::new(),
            blueprint: options.blueprint,
            figure_copies: options.figure_copies,
            footer: options.footer,
            counts: SampleCounts::default(),
            live,
            rec,
        })
    }

    /// The recording stream into the file at `path` (and with
    /// [`TraceOptions::live`] also to that viewer, whose handle comes along).
    fn open_recording(
        path: &Path,
        recording_id: &str,
        options: &TraceOptions,
    ) -> Result<(RecordingStream, Option<crate::live::LiveHandle>), TraceError> {
        let mut builder = RecordingStreamBuilder::new(APP_ID)
            .recording_id(recording_id)
            // The logger's whole job is the file: ignore a `RERUN=off` in the environment.
            .enabled(true);
        if let Some(name) = &options.recording_name {
            // An explicit recording id turns the properties chunk off in the
            // SDK (the viewer then lists the run as `<unknown>`): back on.
            builder = builder.recording_name(name.clone()).send_properties(true);
        }
        let create = |reason: String| TraceError::Create {
            path: path.to_path_buf(),
            reason,
        };
        let file_options = rerun::sink::FileSinkOptions {
            write_footer: options.footer,
        };
        Ok(match &options.live {
            None => {
                let file = rerun::sink::FileSink::with_options(path, file_options)
                    .map_err(|e| create(e.to_string()))?;
                let sinks: Vec<Box<dyn rerun::sink::LogSink>> = vec![Box::new(file)];
                (
                    builder
                        .set_sinks(sinks)
                        .map_err(|e| create(e.to_string()))?,
                    None,
                )
            }
            Some(url) => {
                let uri = crate::live::parse_url(url).map_err(TraceError::Live)?;
                let file = rerun::sink::FileSink::with_options(path, file_options)
                    .map_err(|e| create(e.to_string()))?;
                let (sink, handle) = crate::live::connect(uri);
                let sinks: Vec<Box<dyn rerun::sink::LogSink>> =
                    vec![Box::new(file), Box::new(sink)];
                let rec = builder
                    .set_sinks(sinks)
                    .map_err(|e| create(e.to_string()))?;
                (rec, Some(handle))
            }
        })
    }

    /// The paper figures' copies of their series (`n` rows per block, each
    /// figure's parts in its colours), and one extent per figure.
    fn figure_blocks(n: usize) -> (Vec<FigurePart>, Vec<Extent>) {
        let mut figure_parts = Vec::new();
        let mut extents = Vec::new();
        for (i, fig) in blueprint::paper_figures().iter().enumerate() {
            extents.push(Extent::new());
            let mut colour = FIGURE_COLOURS.iter().cycle();
            for (((group, _), columns), labels) in
                fig.parts.iter().zip(fig.columns()).zip(fig.labels())
            {
                let mut block = Block::new(fig.entity(*group), labels, Style::Lines, n);
                block.colors = Some(
                    columns
                        .iter()
                        .zip(&mut colour)
                        .map(|(_, &(r, g, b))| Color::from_rgb(r, g, b))
                        .collect(),
                );
                figure_parts.push(FigurePart {
                    source: group.entity(),
                    columns,
                    figure: i,
                    block,
                });
            }
        }
        (figure_parts, extents)
    }

    /// The rig's common start (`RigControl.start_mono_ns`): from now on the
    /// `<process>_clock` timelines count from it.
    pub fn set_clock_origin(&mut self, start_mono_ns: u64) {
        if start_mono_ns > 0 {
            self.clock_origin_ns = Some(start_mono_ns);
        }
    }

    /// The live stream's handle (once): after [`Self::finish`], its
    /// [`crate::live::LiveHandle::finish`] says what the viewer got.
    pub fn take_live(&mut self) -> Option<crate::live::LiveHandle> {
        self.live.take()
    }

    /// Path of the file being written.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Plant-state rows written so far: one per plant tick (`trace.samples`
    /// of `summary.json`).
    pub fn samples(&self) -> u64 {
        self.counts.plant
    }

    /// Rows written so far, per message kind.
    pub fn counts(&self) -> SampleCounts {
        self.counts
    }

    /// Logs the plant truth into `/vehicle`, `/engine`, `/clutch`,
    /// `/driveline` and `/plant` ([`signals::PLANT`]).
    pub fn plant_state(&mut self, s: &PlantState) -> Result<(), TraceError> {
        let o = self.clock_origin_ns;
        let mut row = [0.0; MAX_SIGNALS];
        for (block, group) in self.plant.iter_mut().zip(signals::PLANT) {
            let cells = group.fill(s, &mut row);
            block.push(&self.rec, &s.header, cells, o)?;
            copy_to_figures(
                &self.rec,
                &mut self.figure_parts,
                &mut self.extents,
                group.entity,
                &s.header,
                cells,
            )?;
        }
        self.bus[0].push_msg(&self.rec, &signals::PLANT_BUS, &s.header, s, o)?;
        self.counts.plant += 1;
        Ok(())
    }

    /// Logs what the ECU sees into `/sensors`.
    pub fn sensors(&mut self, s: &Sensors) -> Result<(), TraceError> {
        let o = self.clock_origin_ns;
        self.sensors
            .push_msg(&self.rec, &signals::SENSORS, &s.header, s, o)?;
        self.event.push(
            i64::try_from(s.header.sim_time_ns).unwrap_or(i64::MAX),
            s.engine_torque_demand_nm,
        );
        self.bus[1].push_msg(&self.rec, &signals::SENSORS_BUS, &s.header, s, o)?;
        self.counts.sensors += 1;
        Ok(())
    }

    /// Logs the actuator state into `/actuator`.
    pub fn actuator(&mut self, s: &ActuatorState) -> Result<(), TraceError> {
        let o = self.clock_origin_ns;
        let mut row = [0.0; MAX_SIGNALS];
        let cells = signals::ACTUATOR.fill(s, &mut row);
        self.actuator.push(&self.rec, &s.header, cells, o)?;
        copy_to_figures(
            &self.rec,
            &mut self.figure_parts,
            &mut self.extents,
            signals::ACTUATOR.entity,
            &s.header,
            cells,
        )?;
        self.bus[2].push_msg(&self.rec, &signals::ACTUATOR_BUS, &s.header, s, o)?;
        self.counts.actuator += 1;
        Ok(())
    }

    /// Logs the controller internals into `/controller`.
    pub fn controller(&mut self, s: &ControllerState) -> Result<(), TraceError> {
        let o = self.clock_origin_ns;
        // Its step's number is the command's seq (holds send no state).
        while self
            .pending_cycles
            .front()
            .is_some_and(|&(t, _)| t < s.header.sent_ns)
        {
            self.pending_cycles.pop_front();
        }
        let cycle = match self.pending_cycles.front() {
            Some(&(t, seq)) if t == s.header.sent_ns && t > 0 => i64::from(seq),
            _ => i64::from(s.header.seq),
        };
        let mut row = [0.0; MAX_SIGNALS];
        let cells = signals::CONTROLLER.fill(s, &mut row);
        self.controller
            .push_cycle(&self.rec, &s.header, cycle, cells, o)?;
        copy_to_figures(
            &self.rec,
            &mut self.figure_parts,
            &mut self.extents,
            signals::CONTROLLER.entity,
            &s.header,
            cells,
        )?;
        let cells = signals::CONTROLLER_BUS.fill(s, &mut row);
        self.bus[4].push_cycle(&self.rec, &s.header, cycle, cells, o)?;
        self.counts.controller += 1;
        Ok(())
    }

    /// Logs the command the controller sent into `/command`.
    pub fn command(&mut self, c: &ClutchCommand) -> Result<(), TraceError> {
        let o = self.clock_origin_ns;
        self.command
            .push_msg(&self.rec, &signals::COMMAND, &c.header, c, o)?;
        self.bus[3].push_msg(&self.rec, &signals::COMMAND_BUS, &c.header, c, o)?;
        // Bounded: a stale entry goes as soon as a later state comes.
        if self.pending_cycles.len() >= 4096 {
            self.pending_cycles.pop_front();
        }
        self.pending_cycles
            .push_back((c.header.sent_ns, c.header.seq));
        self.counts.command += 1;
        Ok(())
    }

    /// Logs a process's timing statistics into `/timing/<process>`, at the
    /// tick and simulated time of its header. Counters are logged as f64
    /// (exact below 2^53).
    pub fn timing(&mut self, r: &TimingReport) -> Result<(), TraceError> {
        let idx = match self.timing.iter().position(|(p, _)| *p == r.process) {
            Some(i) => i,
            None => {
                let entity = signals::timing_entity(&process_name(r.process));
                let names = signals::TIMING.series_names();
                self.timing.push((
                    r.process,
                    Block::new(entity, names, Style::Lines, self.block_rows),
                ));
                self.timing.len() - 1
            }
        };
        self.timing[idx]
            .1
            .push_msg(&self.rec, &signals::TIMING, &r.header, r, None)?;
        self.counts.timing += 1;
        Ok(())
    }

    /// Marks a deadline-miss cycle of `process` in `/timing/overruns/<process>`
    /// (value 1 at that tick; drawn as crosses).
    pub fn mark_overrun(
        &mut self,
        process: TaskId,
        tick: u64,
        sim_time_ns: u64,
    ) -> Result<(), TraceError> {
        let idx = match self.overruns.iter().position(|(p, _)| *p == process) {
            Some(i) => i,
            None => {
                let block = Block::new(
                    overrun_entity(process),
                    vec![signals::OVERRUN_MARKER],
                    Style::Points,
                    self.block_rows,
                );
                self.overruns.push((process, block));
                self.overruns.len() - 1
            }
        };
        self.overruns[idx]
            .1
            .push_at(&self.rec, tick, sim_time_ns, &[1.0], None)?;
        self.counts.overruns += 1;
        Ok(())
    }

    fn blocks_mut(&mut self) -> impl Iterator<Item = &mut Block> {
        self.plant
            .iter_mut()
            .chain([
                &mut self.sensors,
                &mut self.actuator,
                &mut self.controller,
                &mut self.command,
            ])
            .chain(self.bus.iter_mut())
            .chain(self.timing.iter_mut().map(|(_, b)| b))
            .chain(self.overruns.iter_mut().map(|(_, b)| b))
            .chain(self.figure_parts.iter_mut().map(|p| &mut p.block))
    }

    /// Where each paper figure opens: on the window around the driver's
    /// event ([`crate::event`]) if the run has one, else the whole run; the
    /// legend where it covers no curve of the figure.
    pub fn placements(&self) -> Vec<blueprint::Placement> {
        let window = self.event.event_ns().map(event_window_ns);
        blueprint::paper_figures()
            .iter()
            .zip(&self.extents)
            .map(|(fig, e)| blueprint::place(&e.spans(), window, &fig.labels().concat()))
            .collect()
    }

    /// Time of the driver's event so far [ns] ([`crate::event`]).
    pub fn event_ns(&self) -> Option<i64> {
        self.event.event_ns()
    }

    fn send_all(&mut self) -> Result<(), TraceError> {
        let rec = self.rec.clone();
        let origin = self.clock_origin_ns;
        for block in self.blocks_mut() {
            block.send(&rec, origin)?;
        }
        Ok(())
    }

    /// Sends every buffered row and blocks until the file writer has handed
    /// it all to the OS: after this returns, a SIGKILL loses nothing written
    /// so far. Call it about once per second. It blocks while the SDK
    /// compresses and writes what is pending: up to ~10 ms for a second of
    /// 1 kHz data on the development machine, so the caller's subscriber
    /// queues must hold that many samples (or flush from another thread).
    pub fn flush(&mut self) -> Result<(), TraceError> {
        self.send_all()?;
        self.rec.flush_blocking().map_err(|e| TraceError::Flush {
            path: self.path.clone(),
            reason: e.to_string(),
        })
    }

    /// Sends everything, writes the footer and closes the file; returns the
    /// final counts. (Dropping the writer does the same but cannot report
    /// errors.)
    pub fn finish(mut self) -> Result<SampleCounts, TraceError> {
        if self.blueprint {
            let placements = self.placements();
            blueprint::send(
                &self.rec,
                &blueprint::trace_layout(Some(&placements), self.figure_copies),
            )?;
        }
        if !self.footer {
            self.rec
                .send_property(
                    FINISHED_PROPERTY,
                    &rerun::TextDocument::new("the writer finished this file"),
                )
                .map_err(|e| TraceError::Flush {
                    path: self.path.clone(),
                    reason: e.to_string(),
                })?;
        }
        self.flush()?;
        let counts = self.counts;
        // Drop of the last `RecordingStream` handle joins the SDK threads; the
        // file writer writes the footer (the RRD manifest) before exiting.
        drop(self);
        Ok(counts)
    }
}

impl Drop for TraceWriter {
    /// Best effort: send what is still buffered so that an early return or a
    /// panic in the viewer loses as little as possible.
    fn drop(&mut self) {
        if let Err(err) = self.send_all() {
            eprintln!(
                "viewer: could not send the last rows of {}: {err:#}",
                self.path.display()
            );
        }
    }
}

/// The default layout (see [`crate::blueprint::trace_layout`]): the paper
/// figures, every signal group, timing; before the run's event is known.
pub fn default_blueprint() -> rerun::blueprint::Blueprint {
    blueprint::trace_layout(None, true).blueprint
}

/// The one message → trace mapping: every writer of a trace (the logger,
/// `rig run --mode inprocess`, `rig replay`) goes through it.
impl TraceWriter {
    /// Log `msg` on its entity; a message whose producer missed the previous
    /// deadline (`overrun = 1`) also gets its overrun marker.
    pub fn message(&mut self, msg: &hil_core::system::Message) -> Result<(), TraceError> {
        use hil_core::system::Message;
        let overrun =
            |o: u32, h: &hil_core::msg::Header, p| (o == 1).then_some((p, h.tick, h.sim_time_ns));
        let mark = match msg {
            Message::PlantState(p) => {
                self.plant_state(p)?;
                overrun(p.overrun, &p.header, TaskId::Plant)
            }
            Message::Sensors(s) => {
                self.sensors(s)?;
                None
            }
            Message::ActuatorState(a) => {
                self.actuator(a)?;
                overrun(a.overrun, &a.header, TaskId::Actuator)
            }
            Message::Command(c) => {
                self.command(c)?;
                None
            }
            Message::ControllerState(c) => {
                self.controller(c)?;
                overrun(c.overrun, &c.header, TaskId::Controller)
            }
        };
        if let Some((process, tick, sim_time_ns)) = mark {
            self.mark_overrun(process, tick, sim_time_ns)?;
        }
        Ok(())
    }
}
