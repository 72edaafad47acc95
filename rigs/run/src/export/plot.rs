//! PNG figures: the paper's 2×2 run figure and the sweep figure.

use std::fmt;
use std::path::Path;

use anyhow::{anyhow, bail, Context};
use hil_core::msg::{Header, PlantState};
use hil_core::signals::{self, Group, Signal};
use plotters::prelude::*;

use super::font::{ensure_font, FAMILY};
use crate::trace::RunTrace;

/// Size of the [`plot_run`] figure [px].
pub const RUN_FIGURE_PX: (u32, u32) = (1200, 900);
/// Size of the [`plot_sweep`] figure [px].
pub const SWEEP_FIGURE_PX: (u32, u32) = (1200, 560);
/// Series longer than this (within the time window) are min/max decimated.
pub(super) const MAX_POINTS: usize = 2400;

/// Time window of [`plot_run`]; `None` ends use the data's extent.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PlotOptions {
    pub t_from_s: Option<f64>,
    pub t_to_s: Option<f64>,
}

impl PlotOptions {
    /// Whole run.
    pub fn full() -> Self {
        Self::default()
    }

    /// A window from `before_s` before to `after_s` after the driver's
    /// event: the first sample at which the engine-torque demand has moved
    /// by 5 % of its largest excursion from its initial value
    /// ([`viewer::event`], the same as the Rerun figures). Whole run if the
    /// demand never moves.
    pub fn around_event(trace: &RunTrace, before_s: f64, after_s: f64) -> Self {
        match event_time_s(trace) {
            Some(t) => Self {
                t_from_s: Some((t - before_s).max(0.0)),
                t_to_s: Some(t + after_s),
            },
            None => Self::default(),
        }
    }
}

/// Time of the driver's event (see [`PlotOptions::around_event`]) [s]:
/// the rule of the viewer's figures, [`viewer::event`], on the demand the
/// ECU saw.
pub fn event_time_s(trace: &RunTrace) -> Option<f64> {
    let samples = trace.sensors.iter().map(|s| {
        (
            i64::try_from(s.header.sim_time_ns).unwrap_or(i64::MAX),
            s.engine_torque_demand_nm,
        )
    });
    viewer::event::event_time_ns(samples).map(|t| t as f64 / 1e9)
}

pub(super) fn time_s(h: &Header) -> f64 {
    h.sim_time_ns as f64 / 1e9
}

/// One panel of the run figure: a plant signal of the schema.
pub(super) struct RunPanel {
    caption: &'static str,
    /// Axis label; the unit comes from the schema.
    quantity: &'static str,
    group: &'static Group<PlantState>,
    signal: &'static str,
}

impl RunPanel {
    fn signal(&self) -> &'static Signal<PlantState> {
        self.group
            .signal(self.signal)
            .unwrap_or_else(|| panic!("{}: no signal {}", self.group.entity, self.signal))
    }
    pub(super) fn ylabel(&self) -> String {
        format!("{} [{}]", self.quantity, self.signal().unit)
    }
}

/// The paper's layout: (a) top left, (b) top right, (c) bottom left, (d) bottom right.
pub(super) const RUN_PANELS: [RunPanel; 4] = [
    RunPanel {
        caption: "(a) vehicle acceleration",
        quantity: "acceleration",
        group: &signals::VEHICLE,
        signal: "vehicle_accel",
    },
    RunPanel {
        caption: "(b) clutch torque",
        quantity: "clutch torque",
        group: &signals::CLUTCH,
        signal: "clutch_friction_torque",
    },
    RunPanel {
        caption: "(c) clutch wear (friction work)",
        quantity: "friction work",
        group: &signals::CLUTCH,
        signal: "clutch_work",
    },
    RunPanel {
        caption: "(d) clutch normal force",
        quantity: "clamp force",
        group: &signals::CLUTCH,
        signal: "clamp_force",
    },
];

/// Distinct line colours, cycled.
pub(super) const COLOURS: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
];

pub(super) fn colour(i: usize) -> RGBColor {
    COLOURS[i % COLOURS.len()]
}

pub(super) fn plot_err<E: fmt::Debug>(e: E) -> anyhow::Error {
    anyhow!("drawing figure: {e:?}")
}

/// Points of one series inside `[t0, t1]`, non-finite values dropped.
pub(super) fn series(
    trace: &RunTrace,
    get: fn(&PlantState) -> f64,
    t0: f64,
    t1: f64,
) -> Vec<(f64, f64)> {
    trace
        .plant
        .iter()
        .map(|p| (time_s(&p.header), get(p)))
        .filter(|&(t, v)| t >= t0 && t <= t1 && v.is_finite())
        .collect()
}

/// Min/max decimation to about `max_points` points: per bucket the minimum
/// and maximum sample, in time order, so peaks survive.
pub(super) fn decimate(points: Vec<(f64, f64)>, max_points: usize) -> Vec<(f64, f64)> {
    if points.len() <= max_points || max_points < 2 {
        return points;
    }
    let buckets = max_points / 2;
    let per = points.len().div_ceil(buckets);
    let mut out = Vec::with_capacity(2 * buckets + 2);
    for chunk in points.chunks(per) {
        let (mut lo, mut hi) = (0, 0);
        for (i, p) in chunk.iter().enumerate() {
            if p.1 < chunk[lo].1 {
                lo = i;
            }
            if p.1 > chunk[hi].1 {
                hi = i;
            }
        }
        let (a, b) = if lo <= hi { (lo, hi) } else { (hi, lo) };
        out.push(chunk[a]);
        if b != a {
            out.push(chunk[b]);
        }
    }
    out
}

/// A padded value range covering `values` (never empty or inverted).
pub(super) fn padded_range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    let span = hi - lo;
    let pad = if span > 1e-12 * hi.abs().max(lo.abs()).max(1e-300) {
        0.06 * span
    } else {
        0.1 * hi.abs().max(1.0)
    };
    (lo - pad, hi + pad)
}

/// `"clutch work [J]"` → `"clutch work"`.
pub(super) fn without_unit(label: &str) -> &str {
    label
        .split_once(" [")
        .map_or(label, |(name, _)| name)
        .trim_end()
}

pub(super) fn ensure_parent(path: &Path) -> anyhow::Result<()> {
    if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent)
            .with_context(|| format!("creating {}", parent.display()))?;
    }
    Ok(())
}

/// Draws the paper's 2×2 response figure (figs. 14, 15, 19, 22) to the PNG
/// `path`: (a) vehicle acceleration [m/s²], (b) clutch friction torque [Nm],
/// (c) clutch friction work [J] (wear), (d) clamp force [N], against
/// simulated time [s]. Each `(label, trace)` is one overlaid line in its own
/// colour; a shared legend sits under the title. `opts` limits the time
/// window (e.g. [`PlotOptions::around_event`]).
pub fn plot_run(
    path: &Path,
    title: &str,
    runs: &[(&str, &RunTrace)],
    opts: &PlotOptions,
) -> anyhow::Result<()> {
    if runs.is_empty() {
        bail!("plot_run: no runs to plot");
    }
    ensure_font()?;
    ensure_parent(path)?;

    let times = runs
        .iter()
        .flat_map(|(_, t)| t.plant.iter().map(|p| time_s(&p.header)));
    let (data_t0, data_t1) = times.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), t| {
        (a.min(t), b.max(t))
    });
    let (data_t0, data_t1) = if data_t0.is_finite() {
        (data_t0, data_t1)
    } else {
        (0.0, 1.0)
    };
    let t0 = opts.t_from_s.unwrap_or(data_t0);
    let mut t1 = opts.t_to_s.unwrap_or(data_t1);
    if !(t0.is_finite() && t1.is_finite()) || t1 < t0 {
        bail!("plot_run: invalid time window {t0} .. {t1} s");
    }
    if t1 - t0 < 1e-9 {
        t1 = t0 + 1.0;
    }

    let root = BitMapBackend::new(path, RUN_FIGURE_PX).into_drawing_area();
    root.fill(&WHITE).map_err(plot_err)?;
    let root = root
        .margin(8, 0, 0, 0)
        .titled(title, (FAMILY, 28))
        .map_err(plot_err)?;
    let (legend_area, grid) = root.split_vertically(40);
    draw_legend(&legend_area, runs.iter().map(|(name, _)| *name))?;

    for (area, panel) in grid.split_evenly((2, 2)).iter().zip(RUN_PANELS.iter()) {
        let lines: Vec<Vec<(f64, f64)>> = runs
            .iter()
            .map(|(_, trace)| decimate(series(trace, panel.signal().get, t0, t1), MAX_POINTS))
            .collect();
        let (y0, y1) = padded_range(lines.iter().flatten().map(|p| p.1));
        let mut chart = ChartBuilder::on(area)
            .caption(panel.caption, (FAMILY, 20))
            .margin(10)
            .margin_right(22)
            .x_label_area_size(48)
            .y_label_area_size(84)
            .build_cartesian_2d(t0..t1, y0..y1)
            .map_err(plot_err)?;
        chart
            .configure_mesh()
            .x_desc("time [s]")
            .y_desc(panel.ylabel())
            .label_style((FAMILY, 14))
            .axis_desc_style((FAMILY, 16))
            .max_light_lines(4)
            .light_line_style(RGBColor(240, 240, 240))
            .bold_line_style(RGBColor(205, 205, 205))
            .draw()
            .map_err(plot_err)?;
        for (i, line) in lines.into_iter().enumerate() {
            chart
                .draw_series(LineSeries::new(line, colour(i).stroke_width(2)))
                .map_err(plot_err)?;
        }
    }
    root.present().map_err(plot_err)?;
    Ok(())
}

/// A one-line legend: a coloured line segment and the label per run, centred.
pub(super) fn draw_legend<'a, DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    labels: impl Iterator<Item = &'a str> + Clone,
) -> anyhow::Result<()> {
    let text_style =
        TextStyle::from((FAMILY, 18).into_font()).pos(plotters::style::text_anchor::Pos::new(
            plotters::style::text_anchor::HPos::Left,
            plotters::style::text_anchor::VPos::Center,
        ));
    let (seg, gap, space) = (36i32, 8i32, 36i32);
    let widths: Vec<i32> = labels
        .clone()
        .map(|l| {
            area.estimate_text_size(l, &text_style)
                .map(|(w, _)| w as i32)
                .unwrap_or(8 * l.len() as i32)
        })
        .collect();
    let total: i32 = widths.iter().map(|w| seg + gap + w).sum::<i32>()
        + space * (widths.len() as i32 - 1).max(0);
    let (w, h) = area.dim_in_pixel();
    let mut x = ((w as i32 - total) / 2).max(10);
    let y = h as i32 / 2;
    for (i, (label, lw)) in labels.zip(widths).enumerate() {
        let style = colour(i).stroke_width(3);
        area.draw(&PathElement::new(vec![(x, y), (x + seg, y)], style))
            .map_err(plot_err)?;
        area.draw(&Text::new(
            label.to_string(),
            (x + seg + gap, y),
            text_style.clone(),
        ))
        .map_err(plot_err)?;
        x += seg + gap + lw + space;
    }
    Ok(())
}

/// Draws a parameter sweep (fig. 20) to the PNG `path`: two side-by-side
/// panels, (a) `y1` vs `x` and (b) `y2` vs `x`, as lines with markers.
/// `points` are `(x, y1, y2)` in any order (sorted by `x` here); non-finite
/// values are left out of their panel.
#[allow(clippy::type_complexity)] // two panels of a figure, each a label pair and an accessor
pub fn plot_sweep(
    path: &Path,
    title: &str,
    xlabel: &str,
    points: &[(f64, f64, f64)],
    ylabels: (&str, &str),
) -> anyhow::Result<()> {
    if points.is_empty() {
        bail!("plot_sweep: no points to plot");
    }
    ensure_font()?;
    ensure_parent(path)?;
    let mut pts: Vec<(f64, f64, f64)> =
        points.iter().copied().filter(|p| p.0.is_finite()).collect();
    if pts.is_empty() {
        bail!("plot_sweep: no point has a finite x");
    }
    pts.sort_by(|a, b| a.0.total_cmp(&b.0));
    let (x0, x1) = padded_range(pts.iter().map(|p| p.0));

    let root = BitMapBackend::new(path, SWEEP_FIGURE_PX).into_drawing_area();
    root.fill(&WHITE).map_err(plot_err)?;
    let root = root
        .margin(8, 0, 0, 0)
        .titled(title, (FAMILY, 28))
        .map_err(plot_err)?;
    let panels: [(&str, &str, fn(&(f64, f64, f64)) -> f64); 2] =
        [("(a)", ylabels.0, |p| p.1), ("(b)", ylabels.1, |p| p.2)];
    for (i, (area, (tag, ylabel, get))) in root.split_evenly((1, 2)).iter().zip(panels).enumerate()
    {
        let line: Vec<(f64, f64)> = pts
            .iter()
            .map(|p| (p.0, get(p)))
            .filter(|p| p.1.is_finite())
            .collect();
        let (y0, y1) = padded_range(line.iter().map(|p| p.1));
        let mut chart = ChartBuilder::on(area)
            .caption(
                format!("{tag} {} vs {}", without_unit(ylabel), without_unit(xlabel)),
                (FAMILY, 20),
            )
            .margin(10)
            .margin_right(22)
            .x_label_area_size(48)
            .y_label_area_size(84)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(plot_err)?;
        chart
            .configure_mesh()
            .x_desc(xlabel)
            .y_desc(ylabel)
            .label_style((FAMILY, 14))
            .axis_desc_style((FAMILY, 16))
            .max_light_lines(4)
            .light_line_style(RGBColor(240, 240, 240))
            .bold_line_style(RGBColor(205, 205, 205))
            .draw()
            .map_err(plot_err)?;
        let c = colour(i);
        chart
            .draw_series(LineSeries::new(line.iter().copied(), c.stroke_width(2)))
            .map_err(plot_err)?;
        chart
            .draw_series(line.iter().map(|&p| Circle::new(p, 4, c.filled())))
            .map_err(plot_err)?;
    }
    root.present().map_err(plot_err)?;
    Ok(())
}
