//! The overlay recording of a baseline comparison (`compare.rrd`): both
//! runs and the tolerance band of every compared signal on the same
//! `sim_time` / `tick` timelines, with a blueprint that opens on them. The
//! Rerun viewer cannot overlay two recordings, so the comparison writes one
//! that holds both.
//!
//! Layout: `/run/<group>` and `/baseline/<group>` hold every signal group of
//! each recording as in `trace.rrd` (same series names, so
//! [`crate::rrd::read_trace`] reads them back); `/band/<group>/<signal>`
//! holds `[lower, upper]` at the run's samples; `/violation/<group>/<signal>`
//! the run's samples outside the band (points); `/figures/run/<group>/<signal>`
//! and `/figures/baseline/<group>/<signal>` copies of each compared signal
//! alone (so a panel's legend lists just what it plots, see
//! [`crate::blueprint`]; [`crate::rrd::read_trace`] leaves them out). The
//! first tab shows, for the signals that left their band (else the paper's
//! key signals), at most six, run (blue), baseline (grey), band (orange) and
//! violations (red), opening on the run's event ([`crate::event`]) with the
//! legend where it covers no curve; the second every compared signal so;
//! the others each run's groups.

use std::path::Path;

use crate::blueprint::{self as bp, Layout, Placement, Span, FIGURES};
use rerun::blueprint::{Blueprint, Grid, Tabs, TimeSeriesView};
use rerun::components::Color;
use rerun::{RecordingStream, RecordingStreamBuilder, Scalars, SeriesLines, SeriesPoints};

use crate::error::TraceError;
use crate::rrd::{EntityTrace, Trace};
use crate::trace::{APP_ID, SIM_TIME, TICK};

/// Prefix of the run's entities in the overlay.
pub const RUN: &str = "/run";
/// Prefix of the baseline's entities.
pub const BASELINE: &str = "/baseline";
/// Prefix of the tolerance bands.
pub const BAND: &str = "/band";
/// Prefix of the violation markers.
pub const VIOLATION: &str = "/violation";
/// Prefix of the compared signals' copies of the run and the baseline.
pub const RUN_SIGNAL: &str = "/figures/run";
pub const BASELINE_SIGNAL: &str = "/figures/baseline";

/// Series names of a band entity.
pub const BAND_NAMES: [&str; 2] = ["band: lower", "band: upper"];

const RUN_COLOUR: (u8, u8, u8) = (40, 110, 230);
const BASELINE_COLOUR: (u8, u8, u8) = (140, 140, 140);

/// One compared signal: where it is and its band at the run's samples.
#[derive(Debug, Clone)]
pub struct ComparedSignal<'a> {
    /// Entity of the signal in `trace.rrd`, e.g. `/vehicle`.
    pub entity: &'a str,
    /// Series name with unit, e.g. `vehicle_accel [m/s²]`.
    pub series: String,
    /// Run sample times [ns] and ticks, and the band there (NaN: not compared).
    pub sim_time_ns: Vec<i64>,
    pub tick: Vec<i64>,
    pub lower: Vec<f64>,
    pub upper: Vec<f64>,
    /// Run samples outside the band: (sim_time ns, tick, value).
    pub violations: Vec<(i64, i64, f64)>,
}

fn log_err<E: std::fmt::Display>(what: &'static str, entity: &str) -> impl FnOnce(E) -> TraceError {
    let entity = entity.to_string();
    move |e| TraceError::Log {
        what,
        entity,
        reason: e.to_string(),
    }
}

/// Sends rows `[t, tick, values…]` of one entity as one chunk.
fn send(
    rec: &RecordingStream,
    entity: &str,
    sim_time_ns: &[i64],
    tick: &[i64],
    row_major: Vec<f64>,
    width: usize,
) -> Result<(), TraceError> {
    if sim_time_ns.is_empty() || width == 0 {
        return Ok(());
    }
    let columns = Scalars::new(row_major)
        .columns(std::iter::repeat_n(width, sim_time_ns.len()))
        .map_err(log_err("serialising a block", entity))?;
    rec.send_columns(
        entity,
        [
            rerun::TimeColumn::new_duration_nanos(SIM_TIME, sim_time_ns.iter().copied()),
            rerun::TimeColumn::new_sequence(TICK, tick.iter().copied()),
        ],
        columns,
    )
    .map_err(log_err("sending a block", entity))
}

fn copy_entity(rec: &RecordingStream, path: &str, e: &EntityTrace) -> Result<(), TraceError> {
    rec.log_static(
        path,
        &SeriesLines::new().with_names(e.series_names.iter().map(String::as_str)),
    )
    .map_err(log_err("series names", path))?;
    let width = e.values.len();
    let mut rows = Vec::with_capacity(e.len() * width);
    for i in 0..e.len() {
        rows.extend(e.values.iter().map(|c| c[i]));
    }
    send(rec, path, &e.sim_time_ns, &e.tick, rows, width)
}

/// Whether a recording's entity is a signal group (not timing, not bus bookkeeping).
fn is_signal_group(path: &str) -> bool {
    hil_core::signals::fixed_groups()
        .iter()
        .any(|g| g.entity() == path)
}

/// The overlay's entity of a compared signal under `prefix`.
pub fn signal_entity(prefix: &str, entity: &str, series: &str) -> String {
    format!("{prefix}{entity}/{}", crate::trace::strip_unit(series))
}

/// Writes `compare.rrd`: `run` and `baseline` (their signal groups) and
/// the band of every signal in `compared`.
pub fn write_overlay(
    path: &Path,
    name: &str,
    run: &Trace,
    baseline: &Trace,
    compared: &[ComparedSignal<'_>],
) -> Result<(), TraceError> {
    let rec = RecordingStreamBuilder::new(APP_ID)
        .recording_id(format!("compare-{name}"))
        .enabled(true)
        .recording_name(name)
        .send_properties(true)
        .save(path)
        .map_err(|e| TraceError::Create {
            path: path.to_path_buf(),
            reason: e.to_string(),
        })?;
    rec.set_log_time_enabled(false);
    rec.set_log_tick_enabled(false);
    bp::send(&rec, &layout(run, baseline, compared))?;
    for (prefix, t) in [(RUN, run), (BASELINE, baseline)] {
        for (entity, e) in t.entities.iter().filter(|(p, _)| is_signal_group(p)) {
            copy_entity(&rec, &format!("{prefix}{entity}"), e)?;
        }
    }
    for c in compared {
        for (prefix, t, label, (r, g, b)) in [
            (RUN_SIGNAL, run, "run", RUN_COLOUR),
            (BASELINE_SIGNAL, baseline, "baseline", BASELINE_COLOUR),
        ] {
            let Some((times, values)) = t.series(c.entity, &c.series) else {
                continue;
            };
            let copy = signal_entity(prefix, c.entity, &c.series);
            rec.log_static(
                copy.as_str(),
                &SeriesLines::new()
                    .with_names([format!("{label}: {}", c.series)])
                    .with_colors([Color::from_rgb(r, g, b)]),
            )
            .map_err(log_err("series names", &copy))?;
            let ticks = t.entity(c.entity).map_or(&[][..], |e| &e.tick[..]);
            send(&rec, &copy, times, ticks, values.to_vec(), 1)?;
        }
        let band = signal_entity(BAND, c.entity, &c.series);
        rec.log_static(
            band.as_str(),
            &SeriesLines::new()
                .with_names(BAND_NAMES)
                .with_colors([Color::from_rgb(255, 160, 40); 2]),
        )
        .map_err(log_err("series names", &band))?;
        let rows: Vec<f64> = c
            .lower
            .iter()
            .zip(&c.upper)
            .flat_map(|(l, u)| [*l, *u])
            .collect();
        send(&rec, &band, &c.sim_time_ns, &c.tick, rows, 2)?;
        let viol = signal_entity(VIOLATION, c.entity, &c.series);
        rec.log_static(
            viol.as_str(),
            &SeriesPoints::new()
                .with_names(["outside the band"])
                .with_colors([Color::from_rgb(230, 30, 30)])
                .with_markers([rerun::components::MarkerShape::Cross]),
        )
        .map_err(log_err("series names", &viol))?;
        let (t, k, v): (Vec<i64>, Vec<i64>, Vec<f64>) = c.violations.iter().fold(
            (vec![], vec![], vec![]),
            |(mut t, mut k, mut v), &(a, b, x)| {
                t.push(a);
                k.push(b);
                v.push(x);
                (t, k, v)
            },
        );
        send(&rec, &viol, &t, &k, v, 1)?;
    }
    rec.flush_blocking().map_err(|e| TraceError::Flush {
        path: path.to_path_buf(),
        reason: e.to_string(),
    })?;
    Ok(())
}

/// The run's event ([`crate::event`]) from its `/sensors` demand.
fn event_ns(run: &Trace) -> Option<i64> {
    let (t, v) = run.series(hil_core::signals::SENSORS.entity, "engine_torque_demand")?;
    crate::event::event_time_ns(t.iter().copied().zip(v.iter().copied()))
}

fn points<'a>(t: &'a [i64], v: &'a [f64]) -> impl Iterator<Item = Span> + 'a {
    t.iter().zip(v).map(|(&t, &v)| Span {
        t0_ns: t,
        t1_ns: t,
        lo: v,
        hi: v,
    })
}

/// What the panel of `c` plots: its entities (those with data) and their
/// legend labels, and where it opens.
fn compared_panel(
    run: &Trace,
    baseline: &Trace,
    c: &ComparedSignal<'_>,
    window: Option<(i64, i64)>,
) -> (Vec<String>, Placement) {
    let mut contents = Vec::new();
    let mut labels = Vec::new();
    let mut spans: Vec<Span> = Vec::new();
    for (prefix, t, label) in [
        (RUN_SIGNAL, run, "run"),
        (BASELINE_SIGNAL, baseline, "baseline"),
    ] {
        if let Some((times, values)) = t.series(c.entity, &c.series) {
            contents.push(signal_entity(prefix, c.entity, &c.series));
            labels.push(format!("{label}: {}", c.series));
            spans.extend(points(times, values));
        }
    }
    if !c.sim_time_ns.is_empty() {
        contents.push(signal_entity(BAND, c.entity, &c.series));
        labels.extend(BAND_NAMES.map(String::from));
        spans.extend(points(&c.sim_time_ns, &c.lower));
        spans.extend(points(&c.sim_time_ns, &c.upper));
    }
    if !c.violations.is_empty() {
        contents.push(signal_entity(VIOLATION, c.entity, &c.series));
        labels.push("outside the band".to_owned());
    }
    (contents, bp::place(&spans, window, &labels))
}

/// Signals the first tab shows when no more than [`FIRST_TAB_PANELS`]
/// signals left their band: those of the paper's figures.
const KEY_SIGNALS: [(&str, &str); 6] = [
    ("/vehicle", "vehicle_accel"),
    ("/clutch", "clutch_friction_torque"),
    ("/clutch", "clutch_work"),
    ("/clutch", "clamp_force"),
    ("/clutch", "clutch_slip_speed"),
    ("/engine", "engine_speed"),
];
/// Panels of the first tab (a 2×3 grid stays readable).
const FIRST_TAB_PANELS: usize = 6;

fn layout(run: &Trace, baseline: &Trace, compared: &[ComparedSignal<'_>]) -> Layout {
    let window = event_ns(run).map(crate::event::event_window_ns);
    let mut properties = Vec::new();
    let mut panel = |c: &ComparedSignal<'_>| {
        let (contents, placement) = compared_panel(run, baseline, c, window);
        let view = TimeSeriesView::new(format!("{}/{}: run vs baseline", c.entity, c.series))
            .with_origin(FIGURES)
            .with_contents(contents);
        let (view, path) = bp::view_with_path(view);
        properties.extend(bp::view_properties(&path, &placement));
        view
    };
    // First the signals outside their band, then the paper's.
    let is_key = |c: &ComparedSignal<'_>, (e, s): &(&str, &str)| {
        c.entity == *e && crate::trace::strip_unit(&c.series) == *s
    };
    let key = KEY_SIGNALS.iter().filter_map(|k| {
        compared
            .iter()
            .find(|c| c.violations.is_empty() && is_key(c, k))
    });
    let first: Vec<&ComparedSignal<'_>> = compared
        .iter()
        .filter(|c| !c.violations.is_empty())
        .chain(key)
        .take(FIRST_TAB_PANELS)
        .collect();
    let first_tab = Grid::new(first.into_iter().map(&mut panel).collect::<Vec<_>>())
        .with_grid_columns(2)
        .with_name("Run vs baseline");
    let all_tab = Grid::new(compared.iter().map(&mut panel).collect::<Vec<_>>())
        .with_grid_columns(3)
        .with_name("All compared signals");
    let groups = |prefix: &str, t: &Trace, tab: &str| {
        Grid::new(
            t.entities
                .keys()
                .filter(|p| is_signal_group(p))
                .map(|p| {
                    TimeSeriesView::new(format!("{tab}{p}"))
                        .with_origin(format!("{prefix}{p}"))
                        .into()
                })
                .collect::<Vec<_>>(),
        )
        .with_grid_columns(2)
        .with_name(tab)
    };
    Layout {
        blueprint: Blueprint::new(Tabs::new([
            first_tab.into(),
            all_tab.into(),
            groups(RUN, run, "run").into(),
            groups(BASELINE, baseline, "baseline").into(),
        ]))
        .with_time_panel(bp::time_panel()),
        properties,
    }
}
