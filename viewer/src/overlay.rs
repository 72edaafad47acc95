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
//! the run's samples outside the band (points). The first tab shows, per
//! compared signal, run (blue), baseline (grey), band (orange) and
//! violations (red); the others each run's groups.

use std::path::Path;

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
        .with_default_blueprint(blueprint(run, baseline, compared))
        .save(path)
        .map_err(|e| TraceError::Create {
            path: path.to_path_buf(),
            reason: e.to_string(),
        })?;
    rec.set_log_time_enabled(false);
    rec.set_log_tick_enabled(false);
    for (prefix, t) in [(RUN, run), (BASELINE, baseline)] {
        for (entity, e) in t.entities.iter().filter(|(p, _)| is_signal_group(p)) {
            copy_entity(&rec, &format!("{prefix}{entity}"), e)?;
        }
    }
    for c in compared {
        let band = signal_entity(BAND, c.entity, &c.series);
        rec.log_static(
            band.as_str(),
            &SeriesLines::new()
                .with_names(["lower", "upper"])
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

/// Mask and colour selecting `series` of an entity with `names`, renamed
/// `label: series`.
fn one_series(names: &[String], series: &str, label: &str, color: Color) -> SeriesLines {
    SeriesLines::new()
        .with_visible_series(names.iter().map(|n| n == series))
        .with_names(names.iter().map(|n| format!("{label}: {n}")))
        .with_colors(std::iter::repeat_n(color, names.len()))
}

fn blueprint(run: &Trace, baseline: &Trace, compared: &[ComparedSignal<'_>]) -> Blueprint {
    let names = |t: &Trace, e: &str| {
        t.entity(e)
            .map(|e| e.series_names.clone())
            .unwrap_or_default()
    };
    let views = compared.iter().map(|c| {
        let (r, b) = (
            format!("{RUN}{}", c.entity),
            format!("{BASELINE}{}", c.entity),
        );
        let (band, viol) = (
            signal_entity(BAND, c.entity, &c.series),
            signal_entity(VIOLATION, c.entity, &c.series),
        );
        TimeSeriesView::new(format!(
            "{}{}: run vs baseline",
            c.entity,
            "/".to_owned() + &c.series
        ))
        .with_origin("/")
        .with_contents([r.clone(), b.clone(), band, viol])
        .with_override(
            r,
            &one_series(
                &names(run, c.entity),
                &c.series,
                "run",
                Color::from_rgb(40, 110, 230),
            ),
        )
        .with_override(
            b,
            &one_series(
                &names(baseline, c.entity),
                &c.series,
                "baseline",
                Color::from_rgb(140, 140, 140),
            ),
        )
        .into()
    });
    let compared_tab = Grid::new(views)
        .with_grid_columns(2)
        .with_name("Run vs baseline");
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
    Blueprint::new(Tabs::new([
        compared_tab.into(),
        groups(RUN, run, "run").into(),
        groups(BASELINE, baseline, "baseline").into(),
    ]))
    .with_time_panel(
        rerun::blueprint::TimePanel::new()
            .with_timeline(SIM_TIME)
            .with_play_state(rerun::blueprint::components::PlayState::Following),
    )
}
