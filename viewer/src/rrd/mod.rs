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
//!
//! [`read_trace`] keeps everything, in columns. [`scan()`] hands the same
//! pass to a [`RowSink`] block by block, for readers that need not hold the
//! decoded trace (the MDF 4 export: memory bounded, however long the run).

use std::collections::BTreeMap;
use std::fmt;
use std::path::{Path, PathBuf};

use hil_core::msg::Header;
use hil_core::signals::Group;

use crate::error::ReadError;
use crate::trace::strip_unit;

mod columns;
mod scan;
mod windows;

pub use scan::{RowSink, Rows};
pub use windows::{scan_windows, scan_windows_keeping, Windowed};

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
        series_index(&self.series_names, name)
    }

    /// `(sim_time_ns, values)` of one series.
    pub fn series(&self, name: &str) -> Option<(&[i64], &[f64])> {
        let i = self.index_of(name)?;
        Some((&self.sim_time_ns, &self.values[i]))
    }
}

/// Index of a series among `names` (with units), by its full name
/// (`"vehicle_accel [m/s²]"`) or its name without unit (`"vehicle_accel"`).
pub fn series_index(names: &[String], name: &str) -> Option<usize> {
    names
        .iter()
        .position(|s| s == name || strip_unit(s) == name)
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
    let mut columns = columns::Columns::default();
    let mut trace = scan::scan(path, figures, &mut columns)?;
    trace.entities = columns.finish();
    Ok(trace)
}

/// Streams the `.rrd` at `path` into `sink` block by block (its entities
/// other than the figures' copies), for readers that keep less than the
/// whole decoded trace; the returned [`Trace`] has the recording's own
/// fields and no entities.
pub fn scan(path: impl AsRef<Path>, sink: &mut dyn RowSink) -> Result<Trace, ReadError> {
    scan::scan(path.as_ref(), false, sink)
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
