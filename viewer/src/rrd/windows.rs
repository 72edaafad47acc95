//! One pass over a recording, handed on in windows of simulated time: the
//! wanted entities' rows up to an instant every one of them has reached,
//! as a small [`Trace`] of their own, then dropped. A reader that computes
//! from the messages (the metrics, the link ages) keeps what it computes,
//! never the decoded trace. Every other entity is only counted, for the
//! [`Summary`].
//!
//! The windows are exact slices of what [`super::read_trace`] gives: an
//! entity's rows in order, cut where all wanted entities have rows up to
//! the same (`sim_time`, `tick`). A file whose entity's rows are not in
//! time order (never written by the rig's logger) cannot be cut that way:
//! [`Windowed::out_of_order`] says so and the reader reads it whole.

use std::collections::BTreeMap;
use std::path::Path;

use super::columns::{finish_entity, Acc};
use super::scan::{RowSink, Rows};
use super::{EntitySummary, Summary, Trace};
use crate::error::ReadError;

/// A row's place in an entity: (`sim_time` [ns], `tick`).
type Key = (i64, i64);

/// What [`scan_windows`] returns besides the windows.
#[derive(Debug)]
pub struct Windowed {
    /// The recording's own fields, with the entities kept whole
    /// ([`scan_windows_keeping`]; none for [`scan_windows`]).
    pub trace: Trace,
    /// Every entity's series, counts and span, as [`super::summary`] gives
    /// them for the whole trace.
    pub summary: Summary,
    /// An entity's rows went back in time: the windows handed on are not
    /// the trace's; read it whole instead.
    pub out_of_order: bool,
}

/// Counts of one entity (wanted or not).
#[derive(Default)]
struct Stats {
    names: Option<Vec<String>>,
    width: usize,
    samples: usize,
    first: Option<Key>,
    last: Option<Key>,
}

struct Windows<'f> {
    wants: &'f dyn Fn(&str) -> bool,
    keeps: &'f dyn Fn(&str) -> bool,
    /// The entities kept whole (not wanted in windows, but kept).
    whole: BTreeMap<String, Acc>,
    on_window: &'f mut dyn FnMut(&Trace),
    path: std::path::PathBuf,
    /// The wanted entities' rows not yet handed on.
    buffered: BTreeMap<String, Acc>,
    /// The last row buffered, per wanted entity.
    reached: BTreeMap<String, Key>,
    /// The last window's boundary: every row after it is later.
    handed: Option<Key>,
    stats: BTreeMap<String, Stats>,
    rows_buffered: usize,
    window_rows: usize,
    out_of_order: bool,
}

impl RowSink for Windows<'_> {
    fn names(&mut self, entity: &str, names: Vec<String>) {
        if (self.wants)(entity) {
            self.buffered.entry(entity.to_string()).or_default().names = Some(names.clone());
        } else if (self.keeps)(entity) {
            self.whole.entry(entity.to_string()).or_default().names = Some(names.clone());
        }
        self.stats.entry(entity.to_string()).or_default().names = Some(names);
    }

    fn rows(&mut self, entity: &str, rows: Rows<'_>) {
        let keys = || {
            rows.sim_time_ns
                .iter()
                .zip(rows.tick)
                .map(|(&s, &t)| (s, t))
        };
        let s = self.stats.entry(entity.to_string()).or_default();
        s.width = rows.width;
        s.samples += rows.len();
        for k in keys() {
            s.first = Some(s.first.map_or(k, |f| f.min(k)));
            s.last = Some(s.last.map_or(k, |l| l.max(k)));
        }
        if !(self.wants)(entity) {
            if (self.keeps)(entity) {
                self.whole.entry(entity.to_string()).or_default().push(rows);
            }
            return;
        }
        if self.out_of_order {
            return;
        }
        // Each row after the entity's previous one and after the last
        // window (a row at or before it would belong to a window handed on).
        let reached = self.reached.get(entity).copied();
        let handed = self.handed;
        let in_order = keys()
            .try_fold(reached, |prev, k| {
                let late = handed.is_some_and(|h| k <= h) || prev.is_some_and(|p| k < p);
                (!late).then_some(Some(k))
            })
            .is_some();
        if !in_order {
            self.out_of_order = true;
            self.buffered.clear();
            return;
        }
        if let Some(k) = keys().next_back() {
            self.reached.insert(entity.to_string(), k);
        }
        self.buffered
            .entry(entity.to_string())
            .or_default()
            .push(rows);
        self.rows_buffered += rows.len();
        // An entity's series names are a static chunk that the SDK's
        // batcher may write after its first rows: a window waits for them
        // (a window without them would name its columns by index).
        if self.rows_buffered >= self.window_rows
            && self.buffered.values().all(|a| a.names.is_some())
        {
            self.hand_on(None, None);
        }
    }
}

impl Windows<'_> {
    /// Hands on every buffered row up to the instant all wanted entities
    /// have reached (`upto`: this one instead; `last`: the recording's own
    /// fields, for the window that ends the file).
    fn hand_on(&mut self, upto: Option<Key>, last: Option<&Trace>) {
        let Some(boundary) = upto.or_else(|| self.reached.values().min().copied()) else {
            return;
        };
        let mut window = match last {
            Some(t) => t.clone(),
            None => Trace {
                path: self.path.clone(),
                // The window's rows are whole: every entity of a message has
                // the same rows up to the boundary.
                finished: true,
                ..Trace::default()
            },
        };
        self.handed = Some(boundary);
        for (entity, acc) in &mut self.buffered {
            let n = acc.rows_upto(boundary);
            self.rows_buffered -= n;
            window
                .entities
                .insert(entity.clone(), finish_entity(acc.take_front(n)));
        }
        (self.on_window)(&window);
    }
}

/// Scans the `.rrd` at `path` (its entities other than the figures'
/// copies), handing the entities `wants` accepts to `on_window` in windows
/// of about `window_rows` rows (all entities together), the last one with
/// the recording's own fields (`finished`, `stopped_early`, …).
pub fn scan_windows(
    path: &Path,
    wants: &dyn Fn(&str) -> bool,
    window_rows: usize,
    on_window: &mut dyn FnMut(&Trace),
) -> Result<Windowed, ReadError> {
    scan_windows_keeping(path, wants, &|_| false, window_rows, on_window)
}

/// [`scan_windows`], also keeping whole the entities `keeps` accepts of
/// those `wants` does not (small ones, e.g. the timing reports, whose rows
/// are too sparse to cut windows at): they come in [`Windowed::trace`], as
/// [`super::read_trace`] gives them.
pub fn scan_windows_keeping(
    path: &Path,
    wants: &dyn Fn(&str) -> bool,
    keeps: &dyn Fn(&str) -> bool,
    window_rows: usize,
    on_window: &mut dyn FnMut(&Trace),
) -> Result<Windowed, ReadError> {
    let mut w = Windows {
        wants,
        keeps,
        whole: BTreeMap::new(),
        on_window,
        path: path.to_path_buf(),
        buffered: BTreeMap::new(),
        reached: BTreeMap::new(),
        handed: None,
        stats: BTreeMap::new(),
        rows_buffered: 0,
        window_rows: window_rows.max(1),
        out_of_order: false,
    };
    let mut trace = super::scan::scan(path, false, &mut w)?;
    if !w.out_of_order {
        w.hand_on(Some((i64::MAX, i64::MAX)), Some(&trace));
    }
    let summary = summary_of(&trace, &w.stats);
    trace.entities = std::mem::take(&mut w.whole)
        .into_iter()
        .map(|(entity, acc)| (entity, finish_entity(acc)))
        .collect();
    Ok(Windowed {
        trace,
        summary,
        out_of_order: w.out_of_order,
    })
}

/// The [`Summary`] of the whole trace, from the counts.
fn summary_of(trace: &Trace, stats: &BTreeMap<String, Stats>) -> Summary {
    let mut whole = trace.clone();
    whole.entities.clear();
    let mut s = super::summary(&whole);
    s.entities = stats
        .iter()
        .map(|(entity, st)| {
            let mut series = st.names.clone().unwrap_or_default();
            for c in series.len()..st.width {
                series.push(c.to_string());
            }
            EntitySummary {
                entity: entity.clone(),
                series,
                samples: st.samples,
                first_ns: st.first.map(|k| k.0),
                last_ns: st.last.map(|k| k.0),
                first_tick: st.first.map(|k| k.1),
                last_tick: st.last.map(|k| k.1),
            }
        })
        .collect();
    s.total_samples = s.entities.iter().map(|e| e.samples).sum();
    s.first_ns = s.entities.iter().filter_map(|e| e.first_ns).min();
    s.last_ns = s.entities.iter().filter_map(|e| e.last_ns).max();
    s
}
