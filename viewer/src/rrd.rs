//! Reading a clutch-hil `.rrd` back into plain columns, without a viewer.
//!
//! The file is scanned linearly with `re_log_encoding`'s decoder, so it does
//! not need the footer: the file of a killed writer is read up to the last
//! complete message (everything up to the writer's last flush). Only the
//! recording store is read; the embedded blueprint is counted and skipped.
//!
//! What is understood is what [`crate::trace`] writes: per entity a
//! `Scalars` column whose rows are `[series 0, series 1, …]`, on the
//! `sim_time` (ns) and `tick` timelines, with names from a static
//! `SeriesLines`/`SeriesPoints`. Chunks of other shapes are counted in
//! [`Trace::skipped_chunks`] and otherwise ignored.

use std::collections::BTreeMap;
use std::fmt;
use std::io::BufReader;
use std::path::{Path, PathBuf};

use rerun::external::arrow::array::{Array as _, AsArray as _, ListArray};
use rerun::external::arrow::datatypes::Float64Type;
use rerun::log::{Chunk, LogMsg};
use rerun::{RecordingInfo, Scalars, SeriesLines, SeriesPoints, StoreKind, TimelineName};

use hil_core::msg::Header;
use hil_core::signals::Group;

use crate::error::ReadError;
use crate::trace::{strip_unit, SIM_TIME, TICK};

/// The signals of one entity, sorted by (`sim_time`, `tick`), concatenated
/// across chunks.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct EntityTrace {
    /// Series names with units, one per column of `values`.
    pub series_names: Vec<String>,
    /// `sim_time` of each row [ns].
    pub sim_time_ns: Vec<i64>,
    /// `tick` of each row.
    pub tick: Vec<i64>,
    /// One column per series, each as long as `sim_time_ns`.
    pub values: Vec<Vec<f64>>,
}

impl EntityTrace {
    /// Number of rows (samples).
    pub fn len(&self) -> usize {
        self.sim_time_ns.len()
    }

    /// True when the entity has no rows.
    pub fn is_empty(&self) -> bool {
        self.sim_time_ns.is_empty()
    }

    /// Column index of a series, by its full name (`"vehicle_accel [m/s²]"`)
    /// or its name without unit (`"vehicle_accel"`).
    pub fn index_of(&self, name: &str) -> Option<usize> {
        self.series_names
            .iter()
            .position(|s| s == name || strip_unit(s) == name)
    }

    /// `(sim_time_ns, values)` of one series.
    pub fn series(&self, name: &str) -> Option<(&[i64], &[f64])> {
        let i = self.index_of(name)?;
        Some((&self.sim_time_ns, &self.values[i]))
    }
}

/// Everything [`read_trace`] found in a file.
#[derive(Debug, Clone, Default)]
pub struct Trace {
    /// File read.
    pub path: PathBuf,
    /// Application id of the recording (`clutch-hil` for ours).
    pub application_id: Option<String>,
    /// Recording id (the rig session id).
    pub recording_id: Option<String>,
    /// Per entity path (`/vehicle`, `/timing/plant`, …).
    pub entities: BTreeMap<String, EntityTrace>,
    /// The file ends with Rerun's footer (RRD manifest).
    pub has_footer: bool,
    /// The writer finished the file: its footer, or in a file written
    /// without one (a long run, [`crate::trace::footer_for`]) the rig's
    /// finish mark ([`crate::trace::FINISHED_PROPERTY`]). A file without
    /// either is one whose writer stopped mid-write.
    pub finished: bool,
    /// Why the scan stopped before the end of the file, if it did (a corrupt
    /// message; a cut-off last message is not an error, it is just not read).
    pub stopped_early: Option<String>,
    /// Recording chunks read (static and temporal).
    pub chunks: usize,
    /// Chunks of the blueprint store (layout), not data.
    pub blueprint_chunks: usize,
    /// The recording's name (`RecordingInfo:name` in `/__properties`): what
    /// the Rerun viewer shows in its recordings list (`<unknown>` if none).
    pub recording_name: Option<String>,
    /// Timeline the blueprint's time panel opens on (`sim_time` for ours).
    pub blueprint_timeline: Option<String>,
    /// The blueprint's play state (`Following`: the cursor at the end, the
    /// whole run in view; `Playing` starts from the first sample).
    pub blueprint_play_state: Option<String>,
    /// Recording chunks whose shape is not a clutch-hil series block.
    pub skipped_chunks: usize,
    /// Every timeline the recording's chunks carry (ours:
    /// [`hil_core::signals::timeline::ALL`]).
    pub timelines: std::collections::BTreeSet<String>,
}

impl Trace {
    /// `(sim_time_ns, values)` of series `name` (with or without unit) of `entity`.
    pub fn series(&self, entity: &str, name: &str) -> Option<(&[i64], &[f64])> {
        self.entities.get(entity)?.series(name)
    }

    /// The entity of that path.
    pub fn entity(&self, entity: &str) -> Option<&EntityTrace> {
        self.entities.get(entity)
    }
}

impl Trace {
    /// Rebuilds the messages of type `T` logged under `groups` (a message
    /// table of [`hil_core::signals`]), one per row of the groups' entities,
    /// with the header's tick and simulated time from the rows' timelines.
    ///
    /// Every entity is read on its own rows; the groups of one message must
    /// have the same rows (in a file without footer: the same first rows,
    /// and the message ends where the shortest group ends). Fails (naming the file, entity and series) when
    /// an entity or series is missing or a column has another length: a
    /// missing signal never silently becomes 0. Returns `Ok(None)` when none
    /// of the entities exists (the process sent nothing).
    pub fn messages<T: Default>(
        &self,
        groups: &[&'static Group<T>],
        header: fn(&mut T) -> &mut Header,
    ) -> Result<Option<Vec<T>>, ReadError> {
        let schema = |reason: String| ReadError::Schema {
            path: self.path.clone(),
            reason,
        };
        if groups.iter().all(|g| self.entity(g.entity).is_none()) {
            return Ok(None);
        }
        let mut entities = Vec::with_capacity(groups.len());
        for g in groups {
            let e = self
                .entity(g.entity)
                .ok_or_else(|| schema(format!("no {} data", g.entity)))?;
            entities.push(e);
        }
        // The rows every group has. A file without footer (a logger stopped
        // mid-write) ends each entity after its last flushed block, so the
        // groups of one message may stop at different rows: then the common
        // prefix is the message's. A finished file must agree exactly.
        let rows: &[i64] = &entities[0].tick;
        let mut n = rows.len();
        for (g, e) in groups.iter().zip(&entities).skip(1) {
            let common = n.min(e.len());
            let agree = e.tick[..common] == rows[..common];
            if !(agree && (e.len() == n || !self.finished)) {
                return Err(schema(format!(
                    "{}: {} rows, not on the rows of {} ({})",
                    g.entity,
                    e.len(),
                    groups[0].entity,
                    rows.len()
                )));
            }
            n = common;
        }
        let first = entities[0];
        let mut out: Vec<T> = (0..n)
            .map(|i| {
                let mut m = T::default();
                let h = header(&mut m);
                h.tick = first.tick[i] as u64;
                h.sim_time_ns = first.sim_time_ns[i] as u64;
                m
            })
            .collect();
        for (g, e) in groups.iter().zip(&entities) {
            for s in g.signals {
                let (_, v) = e
                    .series(s.series)
                    .ok_or_else(|| schema(format!("{}: series {} missing", g.entity, s.series)))?;
                if v.len() < n {
                    return Err(schema(format!(
                        "{}/{}: {} rows, expected {n}",
                        g.entity,
                        s.series,
                        v.len()
                    )));
                }
                for (m, &x) in out.iter_mut().zip(v) {
                    (s.set)(m, x);
                }
            }
        }
        Ok(Some(out))
    }
}

/// Per-entity accumulator while scanning.
#[derive(Default)]
struct Acc {
    names: Option<Vec<String>>,
    width: Option<usize>,
    sim_time_ns: Vec<i64>,
    tick: Vec<i64>,
    /// Row-major, `width` values per row.
    values: Vec<f64>,
}

/// Reads an `.rrd` written by [`crate::trace::TraceWriter`] (or any file of
/// the same shape). Works on a file without footer as far as it is readable.
///
/// Fails only if the file cannot be opened or does not start like an RRD
/// stream; a corrupt message further on ends the scan and is reported in
/// [`Trace::stopped_early`].
pub fn read_trace(path: impl AsRef<Path>) -> Result<Trace, ReadError> {
    read(path.as_ref(), false)
}

/// Reads only the paper figures' copies of their series
/// (`/figures/…`, see [`crate::blueprint`]) of the `.rrd` at `path`.
pub fn read_figures(path: impl AsRef<Path>) -> Result<Trace, ReadError> {
    read(path.as_ref(), true)
}

/// `figures`: the `/figures/…` entities only, else all others.
fn read(path: &Path, figures: bool) -> Result<Trace, ReadError> {
    let file = std::fs::File::open(path).map_err(|source| ReadError::Open {
        path: path.to_path_buf(),
        source,
    })?;
    let mut decoder =
        re_log_encoding::DecoderApp::decode_lazy(BufReader::with_capacity(1 << 20, file));
    let mut scan = Scan::new(path, figures);
    let mut messages = 0usize;
    for msg in &mut decoder {
        let msg = match msg {
            Ok(msg) => msg,
            Err(err) if messages == 0 => {
                return Err(ReadError::NotRrd {
                    path: path.to_path_buf(),
                    reason: err.to_string(),
                });
            }
            Err(err) => {
                scan.trace.stopped_early = Some(format!("after {messages} messages: {err}"));
                break;
            }
        };
        messages += 1;
        if let Err(err) = scan.message(msg) {
            scan.trace.stopped_early = Some(format!("after {messages} messages: bad chunk: {err}"));
            break;
        }
    }
    if messages == 0 {
        check_rrd_header(path)?;
    }
    // Footers are parsed as they are met; one present means a clean finish.
    let has_footer = decoder.rrd_manifests().is_ok_and(|m| !m.is_empty());
    Ok(scan.finish(has_footer))
}

/// The decoder yields nothing (no error) for a file too short to hold a
/// stream header: an empty or tiny non-RRD file must not read as an empty
/// recording.
fn check_rrd_header(path: &Path) -> Result<(), ReadError> {
    use std::io::Read as _;
    let mut head = Vec::with_capacity(4);
    std::fs::File::open(path)
        .and_then(|f| f.take(4).read_to_end(&mut head))
        .map_err(|source| ReadError::Open {
            path: path.to_path_buf(),
            source,
        })?;
    if head[..] != re_log_encoding::RRD_FOURCC[..] {
        return Err(ReadError::NotRrd {
            path: path.to_path_buf(),
            reason: if head.is_empty() {
                "empty file"
            } else {
                "no RRD stream header"
            }
            .into(),
        });
    }
    Ok(())
}

/// What [`read`] has gathered so far: the trace's own fields, and the
/// entities' rows still to be sorted into columns.
struct Scan {
    trace: Trace,
    accs: BTreeMap<String, Acc>,
    /// Read the `/figures/…` entities (else all others).
    figures: bool,
    sim_time: TimelineName,
    tick: TimelineName,
}

impl Scan {
    fn new(path: &Path, figures: bool) -> Scan {
        Scan {
            trace: Trace {
                path: path.to_path_buf(),
                ..Trace::default()
            },
            accs: BTreeMap::new(),
            figures,
            sim_time: TimelineName::from(SIM_TIME),
            tick: TimelineName::from(TICK),
        }
    }

    /// One message of the file; `Err`: a chunk that does not decode.
    fn message(&mut self, msg: LogMsg) -> Result<(), String> {
        match msg {
            LogMsg::SetStoreInfo(info) if info.info.store_id.kind() == StoreKind::Recording => {
                self.trace.application_id = Some(info.info.store_id.application_id().to_string());
                self.trace.recording_id = Some(info.info.store_id.recording_id().to_string());
            }
            LogMsg::ArrowMsg(store_id, arrow_msg) => {
                let chunk = Chunk::from_arrow_msg(&arrow_msg).map_err(|err| err.to_string())?;
                if store_id.kind() != StoreKind::Recording {
                    self.trace.blueprint_chunks += 1;
                    read_time_panel(&mut self.trace, &chunk);
                } else {
                    self.recording_chunk(&chunk);
                }
            }
            LogMsg::SetStoreInfo(_) | LogMsg::BlueprintActivationCommand(_) => {}
        }
        Ok(())
    }

    /// A chunk of the recording store: its timelines, the finish mark, the
    /// recording's name, or an entity's rows.
    fn recording_chunk(&mut self, chunk: &Chunk) {
        let trace = &mut self.trace;
        trace.chunks += 1;
        for name in chunk.timelines().keys() {
            if !trace.timelines.contains(name.as_str()) {
                trace.timelines.insert(name.to_string());
            }
        }
        if chunk.entity_path()
            == &rerun::EntityPath::properties()
                .join(&rerun::EntityPath::from(crate::trace::FINISHED_PROPERTY))
        {
            trace.finished = true;
            return;
        }
        if chunk.entity_path() == &rerun::EntityPath::properties() {
            let name = RecordingInfo::descriptor_name().component;
            if let Some(name) = last_value::<rerun::components::Name>(chunk, name) {
                trace.recording_name = Some(name.to_string());
            }
            return;
        }
        let path = chunk.entity_path().to_string();
        // The paper figures' copies (`crate::blueprint`) repeat signals read here.
        if path.starts_with(crate::blueprint::FIGURES) != self.figures {
            return;
        }
        let acc = self.accs.entry(path).or_default();
        if !add_chunk(acc, chunk, &self.sim_time, &self.tick) {
            trace.skipped_chunks += 1;
        }
    }

    /// The trace, its entities' rows sorted into columns.
    fn finish(self, has_footer: bool) -> Trace {
        let mut trace = self.trace;
        trace.has_footer = has_footer;
        trace.finished |= trace.has_footer;
        trace.entities = self
            .accs
            .into_iter()
            .filter(|(_, acc)| acc.width.is_some() || acc.names.is_some())
            .map(|(path, acc)| (path, finish_entity(acc)))
            .collect();
        trace
    }
}

/// The last value of `component` in `chunk`, deserialized as `C`.
fn last_value<C: rerun::Loggable>(
    chunk: &Chunk,
    component: rerun::ComponentIdentifier,
) -> Option<C> {
    let list = chunk.components().get_array(component)?;
    let last = list.len().checked_sub(1)?;
    C::from_arrow(&*list.value(last)).ok()?.pop()
}

/// The time panel's timeline and play state, from a blueprint chunk.
fn read_time_panel(trace: &mut Trace, chunk: &Chunk) {
    use rerun::blueprint::components::{PlayState, TimelineName as Timeline};
    use rerun::external::re_sdk_types::blueprint::archetypes::TimePanelBlueprint as Panel;
    if let Some(t) = last_value::<Timeline>(chunk, Panel::descriptor_timeline().component) {
        trace.blueprint_timeline = Some(t.as_str().to_owned());
    }
    if let Some(p) = last_value::<PlayState>(chunk, Panel::descriptor_play_state().component) {
        trace.blueprint_play_state = Some(format!("{p:?}"));
    }
}

/// Folds one chunk into the accumulator; false if the chunk was not understood.
fn add_chunk(acc: &mut Acc, chunk: &Chunk, sim_time: &TimelineName, tick: &TimelineName) -> bool {
    let components = chunk.components();
    if chunk.is_static() {
        let names = [
            SeriesLines::descriptor_names(),
            SeriesPoints::descriptor_names(),
        ]
        .into_iter()
        .find_map(|d| components.get_array(d.component))
        .and_then(last_row_strings);
        return match names {
            Some(names) => {
                acc.names = Some(names);
                true
            }
            None => false,
        };
    }

    let (Some(times), Some(ticks), Some(list)) = (
        chunk.timelines().get(sim_time),
        chunk.timelines().get(tick),
        components.get_array(Scalars::descriptor_scalars().component),
    ) else {
        return false;
    };
    let Some(floats) = list.values().as_primitive_opt::<Float64Type>() else {
        return false;
    };
    let offsets = list.value_offsets();
    let rows = chunk.num_rows();
    if rows == 0 {
        return true;
    }
    // Every row must have the entity's width and no nulls: then the rows are
    // one contiguous row-major slice of the values array.
    let width = (offsets[1] - offsets[0]) as usize;
    let uniform =
        (0..rows).all(|r| !list.is_null(r) && (offsets[r + 1] - offsets[r]) as usize == width);
    if !uniform || width == 0 || acc.width.is_some_and(|w| w != width) || floats.null_count() > 0 {
        return false;
    }
    acc.width = Some(width);
    let (start, end) = (offsets[0] as usize, offsets[rows] as usize);
    acc.values.extend_from_slice(&floats.values()[start..end]);
    acc.sim_time_ns.extend_from_slice(times.times_raw());
    acc.tick.extend_from_slice(ticks.times_raw());
    true
}

/// The strings of the last row of a list-of-strings column.
fn last_row_strings(list: &ListArray) -> Option<Vec<String>> {
    let last = list.len().checked_sub(1)?;
    let row = list.value(last);
    if let Some(s) = row.as_string_opt::<i32>() {
        Some(s.iter().map(|v| v.unwrap_or_default().to_owned()).collect())
    } else {
        let s = row.as_string_opt::<i64>()?;
        Some(s.iter().map(|v| v.unwrap_or_default().to_owned()).collect())
    }
}

/// Sorts the rows by (`sim_time`, `tick`) — stable, so equal stamps keep
/// file order — and splits them into columns.
fn finish_entity(acc: Acc) -> EntityTrace {
    let width = acc.width.unwrap_or(0);
    let rows = acc.sim_time_ns.len();
    let key = |i: usize| (acc.sim_time_ns[i], acc.tick[i]);
    let mut order: Vec<usize> = (0..rows).collect();
    if !(1..rows).all(|i| key(i - 1) <= key(i)) {
        order.sort_by_key(|&i| key(i));
    }
    let mut series_names = acc.names.unwrap_or_default();
    // Unnamed (or short-named) columns get their index as name.
    for c in series_names.len()..width {
        series_names.push(c.to_string());
    }
    // One column per name, always: an entity whose names were written but
    // none of its rows (a file cut early) has empty columns, and names
    // without a value (a malformed file) read as NaN.
    let mut values = vec![Vec::with_capacity(rows); series_names.len()];
    for &i in &order {
        for (c, column) in values.iter_mut().enumerate() {
            column.push(if c < width {
                acc.values[i * width + c]
            } else {
                f64::NAN
            });
        }
    }
    EntityTrace {
        series_names,
        sim_time_ns: order.iter().map(|&i| acc.sim_time_ns[i]).collect(),
        tick: order.iter().map(|&i| acc.tick[i]).collect(),
        values,
    }
}

/// One entity in a [`Summary`].
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct EntitySummary {
    pub entity: String,
    pub series: Vec<String>,
    pub samples: usize,
    /// First and last `sim_time` [ns]; `None` without samples.
    pub first_ns: Option<i64>,
    pub last_ns: Option<i64>,
    pub first_tick: Option<i64>,
    pub last_tick: Option<i64>,
}

/// What `rig inspect` prints about a trace (also serialisable to JSON).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Summary {
    pub path: PathBuf,
    pub recording_id: Option<String>,
    /// Name shown in the viewer's recordings list.
    pub recording_name: Option<String>,
    /// Timeline and play state the embedded blueprint opens on.
    pub blueprint_timeline: Option<String>,
    pub blueprint_play_state: Option<String>,
    pub entities: Vec<EntitySummary>,
    /// Rows over all entities.
    pub total_samples: usize,
    /// Earliest and latest `sim_time` over all entities [ns].
    pub first_ns: Option<i64>,
    pub last_ns: Option<i64>,
    pub has_footer: bool,
    pub finished: bool,
    pub stopped_early: Option<String>,
    pub skipped_chunks: usize,
}

impl Summary {
    /// Covered simulated time [s] (last − first sample).
    pub fn span_s(&self) -> f64 {
        match (self.first_ns, self.last_ns) {
            (Some(a), Some(b)) => (b - a) as f64 * 1e-9,
            _ => 0.0,
        }
    }
}

/// Entities, sample counts and time span of a trace.
pub fn summary(trace: &Trace) -> Summary {
    let entities: Vec<EntitySummary> = trace
        .entities
        .iter()
        .map(|(path, e)| EntitySummary {
            entity: path.clone(),
            series: e.series_names.clone(),
            samples: e.len(),
            first_ns: e.sim_time_ns.first().copied(),
            last_ns: e.sim_time_ns.last().copied(),
            first_tick: e.tick.first().copied(),
            last_tick: e.tick.last().copied(),
        })
        .collect();
    Summary {
        path: trace.path.clone(),
        recording_id: trace.recording_id.clone(),
        recording_name: trace.recording_name.clone(),
        blueprint_timeline: trace.blueprint_timeline.clone(),
        blueprint_play_state: trace.blueprint_play_state.clone(),
        total_samples: entities.iter().map(|e| e.samples).sum(),
        first_ns: entities.iter().filter_map(|e| e.first_ns).min(),
        last_ns: entities.iter().filter_map(|e| e.last_ns).max(),
        entities,
        has_footer: trace.has_footer,
        finished: trace.finished,
        stopped_early: trace.stopped_early.clone(),
        skipped_chunks: trace.skipped_chunks,
    }
}

fn fmt_s(ns: Option<i64>) -> String {
    ns.map_or_else(|| "-".to_owned(), |ns| format!("{:.3}", ns as f64 * 1e-9))
}

impl fmt::Display for Summary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "{}", self.path.display())?;
        if let Some(id) = &self.recording_id {
            writeln!(f, "  recording: {id}")?;
        }
        if let Some(name) = &self.recording_name {
            writeln!(f, "  name: {name}")?;
        }
        if let Some(timeline) = &self.blueprint_timeline {
            writeln!(
                f,
                "  opens on: {timeline} ({})",
                self.blueprint_play_state.as_deref().unwrap_or("-")
            )?;
        }
        writeln!(
            f,
            "  {} entities, {} samples, sim_time {} s .. {} s ({:.3} s){}",
            self.entities.len(),
            self.total_samples,
            fmt_s(self.first_ns),
            fmt_s(self.last_ns),
            self.span_s(),
            match (self.has_footer, self.finished) {
                (true, _) => "",
                (false, true) => ", finished without the footer (a long run)",
                (false, false) => ", no footer (writer did not finish)",
            },
        )?;
        if let Some(why) = &self.stopped_early {
            writeln!(f, "  scan stopped early: {why}")?;
        }
        if self.skipped_chunks > 0 {
            writeln!(
                f,
                "  {} chunks of unknown shape skipped",
                self.skipped_chunks
            )?;
        }
        for e in &self.entities {
            writeln!(
                f,
                "  {:<26} {:>8} samples  {:>9} s .. {:>9} s  ticks {}..{}",
                e.entity,
                e.samples,
                fmt_s(e.first_ns),
                fmt_s(e.last_ns),
                e.first_tick.map_or("-".into(), |t| t.to_string()),
                e.last_tick.map_or("-".into(), |t| t.to_string()),
            )?;
            writeln!(f, "      {}", e.series.join(", "))?;
        }
        Ok(())
    }
}
