//! One linear pass over a clutch-hil `.rrd`: the recording's own fields
//! into a [`Trace`] (without entities), every series block handed to a
//! [`RowSink`] as it is decoded, in file order. What a sink keeps is its
//! own business: [`super::columns`] keeps everything (the decoded trace),
//! a streaming reader keeps one block (bounded memory).

use std::collections::BTreeMap;
use std::io::BufReader;
use std::path::Path;

use rerun::external::arrow::array::{Array as _, AsArray as _, ListArray};
use rerun::external::arrow::datatypes::Float64Type;
use rerun::log::{Chunk, LogMsg};
use rerun::{RecordingInfo, Scalars, SeriesLines, SeriesPoints, StoreKind, TimelineName};

use super::Trace;
use crate::error::ReadError;
use crate::trace::{SIM_TIME, TICK};

/// A block of one entity's rows as the file holds it.
#[derive(Debug, Clone, Copy)]
pub struct Rows<'a> {
    /// `sim_time` of each row [ns].
    pub sim_time_ns: &'a [i64],
    /// `tick` of each row.
    pub tick: &'a [i64],
    /// Values per row (the entity's series, in name order).
    pub width: usize,
    /// `width` values per row, row-major.
    pub values: &'a [f64],
}

impl Rows<'_> {
    /// Number of rows.
    pub fn len(&self) -> usize {
        self.tick.len()
    }

    /// True for a block without rows.
    pub fn is_empty(&self) -> bool {
        self.tick.is_empty()
    }

    /// Row `i`'s values.
    pub fn row(&self, i: usize) -> &[f64] {
        &self.values[i * self.width..(i + 1) * self.width]
    }
}

/// What a scan hands on: per entity its series names (a static chunk,
/// which may come before or after its first rows) and its blocks of rows,
/// in file order. Every block of an entity has the same width (a block of
/// another width is counted in [`Trace::skipped_chunks`], not handed on).
pub trait RowSink {
    /// Whether `entity`'s rows are wanted at all (the others are not
    /// decoded into rows; they still count as chunks).
    fn wants(&self, _entity: &str) -> bool {
        true
    }
    /// The series names of `entity`, with units.
    fn names(&mut self, entity: &str, names: Vec<String>);
    /// A block of `entity`'s rows.
    fn rows(&mut self, entity: &str, rows: Rows<'_>);
}

/// Scans the `.rrd` at `path` into `sink`: the recording store only, the
/// paper figures' copies (`/figures/…`) when `figures`, else every other
/// entity. Returns the recording's own fields, `entities` left empty.
///
/// Fails only if the file cannot be opened or does not start like an RRD
/// stream; a corrupt message further on ends the scan and is reported in
/// [`Trace::stopped_early`].
pub fn scan(path: &Path, figures: bool, sink: &mut dyn RowSink) -> Result<Trace, ReadError> {
    let file = std::fs::File::open(path).map_err(|source| ReadError::Open {
        path: path.to_path_buf(),
        source,
    })?;
    let mut decoder =
        re_log_encoding::DecoderApp::decode_lazy(BufReader::with_capacity(1 << 20, file));
    let mut scan = Scan::new(path, figures, sink);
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
    let mut trace = scan.trace;
    trace.has_footer = decoder.rrd_manifests().is_ok_and(|m| !m.is_empty());
    trace.finished |= trace.has_footer;
    Ok(trace)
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

/// What [`scan`] has gathered so far.
struct Scan<'s> {
    trace: Trace,
    sink: &'s mut dyn RowSink,
    /// Each entity's width, from its first block.
    widths: BTreeMap<String, usize>,
    /// Read the `/figures/…` entities (else all others).
    figures: bool,
    sim_time: TimelineName,
    tick: TimelineName,
}

impl<'s> Scan<'s> {
    fn new(path: &Path, figures: bool, sink: &'s mut dyn RowSink) -> Scan<'s> {
        Scan {
            trace: Trace {
                path: path.to_path_buf(),
                ..Trace::default()
            },
            sink,
            widths: BTreeMap::new(),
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
        if path.starts_with(crate::blueprint::FIGURES) != self.figures || !self.sink.wants(&path) {
            return;
        }
        if !self.add_chunk(&path, chunk) {
            self.trace.skipped_chunks += 1;
        }
    }

    /// Hands one chunk's names or rows to the sink; false if the chunk was
    /// not understood.
    fn add_chunk(&mut self, entity: &str, chunk: &Chunk) -> bool {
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
                    self.sink.names(entity, names);
                    true
                }
                None => false,
            };
        }

        let (Some(times), Some(ticks), Some(list)) = (
            chunk.timelines().get(&self.sim_time),
            chunk.timelines().get(&self.tick),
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
        // Every row must have the entity's width and no nulls: then the rows
        // are one contiguous row-major slice of the values array.
        let width = (offsets[1] - offsets[0]) as usize;
        let uniform =
            (0..rows).all(|r| !list.is_null(r) && (offsets[r + 1] - offsets[r]) as usize == width);
        let known = self.widths.get(entity).copied();
        if !uniform || width == 0 || known.is_some_and(|w| w != width) || floats.null_count() > 0 {
            return false;
        }
        if known.is_none() {
            self.widths.insert(entity.to_string(), width);
        }
        let (start, end) = (offsets[0] as usize, offsets[rows] as usize);
        self.sink.rows(
            entity,
            Rows {
                sim_time_ns: times.times_raw(),
                tick: ticks.times_raw(),
                width,
                values: &floats.values()[start..end],
            },
        );
        true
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
