//! Run outputs on request (SPEC §9): CSV export and PNG figures in the
//! paper's layout.
//!
//! - [`write_csv`]: one CSV per rate group, `plant_1khz.csv` (plant truth,
//!   sensors and actuator, one row per 1 ms tick) and `controller_100hz.csv`
//!   (controller internals and the command it issued, one row per 10 ms).
//!   Columns are the signal schema's ([`hil_bus::signals`]), named with their
//!   units (`vehicle_accel [m/s²]`); values are
//!   written with Rust's shortest round-trip formatting, so parsing a cell
//!   gives back the exact f64.
//! - [`plot_run`]: the paper's 2×2 response figure (figs. 14, 15, 19, 22):
//!   (a) vehicle acceleration, (b) clutch torque, (c) clutch wear (friction
//!   work), (d) clutch normal (clamp) force, every run overlaid in its own
//!   colour ("with vs without controller").
//! - [`plot_sweep`]: two panels against a swept parameter (fig. 20:
//!   acceleration overshoot and clutch work vs controller gain).
//!
//! Figures use plotters' bitmap backend with ab_glyph text; the font is read
//! once at run time from the system (see [`ensure_font`]).

use std::fmt;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use anyhow::{anyhow, bail, Context};
use hil_bus::msg::{ActuatorState, ClutchCommand, ControllerState, Header, PlantState, Sensors};
use hil_bus::schedule::Stamped;
use hil_bus::signals::{self, Group, Kind, Signal};
use plotters::prelude::*;
use plotters::style::FontStyle;

use crate::trace::RunTrace;

// ---------------------------------------------------------------------------
// CSV
// ---------------------------------------------------------------------------

/// File name of the 1 kHz group (plant truth + sensors + actuator).
pub const PLANT_CSV: &str = "plant_1khz.csv";
/// File name of the 100 Hz group (controller state + command).
pub const CONTROLLER_CSV: &str = "controller_100hz.csv";

/// The two leading columns of every file.
const TIME_COLUMN: &str = "time [s]";
const TICK_COLUMN: &str = "tick [-]";

/// One message stream of a rate group: its schema groups ([`signals`]),
/// in column order, and a prefix for its header cells.
struct Part<'a, T: 'static> {
    prefix: &'static str,
    groups: &'a [&'static Group<T>],
    items: &'a [T],
}

impl<T> Part<'_, T> {
    fn columns(&self) -> impl Iterator<Item = &'static Signal<T>> + '_ {
        self.groups.iter().flat_map(|g| g.signals.iter())
    }
}

/// A cell: reals in Rust's shortest round-trip form (parsing gives back the
/// exact f64), counts and flags as integers.
fn cell(out: &mut dyn Write, s: &Signal<impl Sized>, value: f64) -> std::io::Result<()> {
    match s.kind {
        Kind::Real => write!(out, ",{value}"),
        Kind::Count | Kind::Flag => write!(out, ",{}", value as u64),
    }
}

/// Object-safe view of a [`Part`], so one group can mix message types.
trait GroupPart {
    fn len(&self) -> usize;
    fn header_at(&self, i: usize) -> &Header;
    fn write_header(&self, out: &mut dyn Write) -> std::io::Result<()>;
    /// Writes `,cell` per column; empty cells when `i` is `None`.
    fn write_cells(&self, i: Option<usize>, out: &mut dyn Write) -> std::io::Result<()>;
}

impl<T: Stamped + 'static> GroupPart for Part<'_, T> {
    fn len(&self) -> usize {
        self.items.len()
    }
    fn header_at(&self, i: usize) -> &Header {
        self.items[i].header()
    }
    fn write_header(&self, out: &mut dyn Write) -> std::io::Result<()> {
        for c in self.columns() {
            write!(out, ",{}{}", self.prefix, c.series)?;
        }
        Ok(())
    }
    fn write_cells(&self, i: Option<usize>, out: &mut dyn Write) -> std::io::Result<()> {
        match i {
            Some(i) => {
                let item = &self.items[i];
                for c in self.columns() {
                    cell(out, c, (c.get)(item))?;
                }
            }
            None => {
                for _ in self.columns() {
                    out.write_all(b",")?;
                }
            }
        }
        Ok(())
    }
}

/// Header cells of a group, in file order (for tests and documentation).
fn group_header(parts: &[&dyn GroupPart]) -> String {
    let mut buf = Vec::new();
    write!(buf, "{TIME_COLUMN},{TICK_COLUMN}").unwrap();
    for p in parts {
        p.write_header(&mut buf).unwrap();
    }
    String::from_utf8(buf).unwrap()
}

/// Writes one rate group: rows are the union of the parts' ticks (each part
/// sorted by tick, as recorded); a part without a sample at a tick leaves
/// its cells empty, so every row has the same number of columns.
fn write_group(path: &Path, parts: &[&dyn GroupPart]) -> anyhow::Result<()> {
    let mut ticks: Vec<(u64, u64)> = Vec::new();
    for p in parts {
        ticks.extend((0..p.len()).map(|i| {
            let h = p.header_at(i);
            (h.tick, h.sim_time_ns)
        }));
    }
    ticks.sort_unstable_by_key(|&(tick, _)| tick);
    ticks.dedup_by_key(|&mut (tick, _)| tick);

    let file = File::create(path).with_context(|| format!("creating {}", path.display()))?;
    let mut out = BufWriter::with_capacity(1 << 20, file);
    writeln!(out, "{}", group_header(parts))?;
    let mut cursors = vec![0usize; parts.len()];
    for &(tick, sim_time_ns) in &ticks {
        // Division by an exact power of ten is correctly rounded: 1 ms → "0.001".
        write!(out, "{},{}", sim_time_ns as f64 / 1e9, tick)?;
        for (p, c) in parts.iter().zip(cursors.iter_mut()) {
            while *c < p.len() && p.header_at(*c).tick < tick {
                *c += 1;
            }
            let hit = (*c < p.len() && p.header_at(*c).tick == tick).then_some(*c);
            if hit.is_some() {
                *c += 1;
            }
            p.write_cells(hit, &mut out)?;
        }
        out.write_all(b"\n")?;
    }
    out.flush()
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

/// Header row of `plant_1khz.csv`.
pub fn plant_csv_header() -> String {
    let t = RunTrace::default();
    let (p, s, a) = plant_group(&t);
    group_header(&[&p, &s, &a])
}

/// Header row of `controller_100hz.csv`.
pub fn controller_csv_header() -> String {
    let t = RunTrace::default();
    let (c, m) = controller_group(&t);
    group_header(&[&c, &m])
}

fn plant_group(
    trace: &RunTrace,
) -> (
    Part<'_, PlantState>,
    Part<'_, Sensors>,
    Part<'_, ActuatorState>,
) {
    (
        Part {
            prefix: "",
            groups: &signals::PLANT,
            items: &trace.plant,
        },
        Part {
            prefix: "sensor_",
            groups: &[&signals::SENSORS],
            items: &trace.sensors,
        },
        Part {
            prefix: "actuator_",
            groups: &[&signals::ACTUATOR],
            items: &trace.actuator,
        },
    )
}

fn controller_group(trace: &RunTrace) -> (Part<'_, ControllerState>, Part<'_, ClutchCommand>) {
    (
        Part {
            prefix: "",
            groups: &[&signals::CONTROLLER],
            items: &trace.controller,
        },
        Part {
            prefix: "cmd_",
            groups: &[&signals::COMMAND],
            items: &trace.commands,
        },
    )
}

/// Writes `plant_1khz.csv` and `controller_100hz.csv` into `dir` (created
/// if missing) and returns their paths.
///
/// Each file starts with `time [s],tick [-]`, then one column per field,
/// named `name [unit]` (sensor columns prefixed `sensor_`, actuator columns
/// `actuator_`, command columns `cmd_`). One row per tick present in any of
/// the group's streams.
pub fn write_csv(trace: &RunTrace, dir: &Path) -> anyhow::Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let plant_path = dir.join(PLANT_CSV);
    let (p, s, a) = plant_group(trace);
    write_group(&plant_path, &[&p, &s, &a])?;
    let ctrl_path = dir.join(CONTROLLER_CSV);
    let (c, m) = controller_group(trace);
    write_group(&ctrl_path, &[&c, &m])?;
    Ok(vec![plant_path, ctrl_path])
}

// ---------------------------------------------------------------------------
// Fonts
// ---------------------------------------------------------------------------

/// The font tried first.
pub const DEFAULT_FONT: &str = "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf";
/// Environment variable naming a TTF to use instead.
pub const FONT_ENV: &str = "RIG_FONT";
const FONT_DIR: &str = "/usr/share/fonts";
const FAMILY: &str = "sans-serif";

static FONT: OnceLock<Result<PathBuf, String>> = OnceLock::new();

/// Registers a system TrueType font as plotters' `"sans-serif"` (once per
/// process) and returns its path: `$RIG_FONT` if set, else
/// [`DEFAULT_FONT`], else any `*.ttf` under `/usr/share/fonts` (regular
/// sans faces first).
pub fn ensure_font() -> anyhow::Result<&'static Path> {
    match FONT.get_or_init(register_system_font) {
        Ok(p) => Ok(p.as_path()),
        Err(e) => Err(anyhow!("{e}")),
    }
}

fn register_system_font() -> Result<PathBuf, String> {
    let mut candidates: Vec<PathBuf> = Vec::new();
    if let Some(p) = std::env::var_os(FONT_ENV) {
        candidates.push(PathBuf::from(p));
    }
    candidates.push(PathBuf::from(DEFAULT_FONT));
    let mut found = Vec::new();
    find_ttf(Path::new(FONT_DIR), 6, &mut found);
    // Regular sans faces first, then the rest, each alphabetically.
    found.sort_by_key(|p| {
        let name = p
            .file_name()
            .map(|n| n.to_string_lossy().to_lowercase())
            .unwrap_or_default();
        let styled = [
            "bold",
            "italic",
            "oblique",
            "light",
            "mono",
            "math",
            "condensed",
        ]
        .iter()
        .any(|s| name.contains(s));
        (!name.contains("sans"), styled, p.clone())
    });
    candidates.extend(found);
    for path in &candidates {
        let Ok(bytes) = std::fs::read(path) else {
            continue;
        };
        // plotters keeps a 'static reference: the font lives for the process.
        let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
        if plotters::style::register_font(FAMILY, FontStyle::Normal, bytes).is_ok() {
            return Ok(path.clone());
        }
    }
    Err(format!(
        "no usable TrueType font for figures (tried ${FONT_ENV}, {DEFAULT_FONT} and *.ttf under {FONT_DIR}); \
         install one, e.g. `apt-get install fonts-dejavu-core`, or set {FONT_ENV}=/path/to/font.ttf"
    ))
}

fn find_ttf(dir: &Path, depth: u32, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let p = e.path();
        if p.is_dir() {
            if depth > 0 {
                find_ttf(&p, depth - 1, out);
            }
        } else if p.extension().is_some_and(|x| x.eq_ignore_ascii_case("ttf")) {
            out.push(p);
        }
    }
}

// ---------------------------------------------------------------------------
// Figures
// ---------------------------------------------------------------------------

/// Size of the [`plot_run`] figure [px].
pub const RUN_FIGURE_PX: (u32, u32) = (1200, 900);
/// Size of the [`plot_sweep`] figure [px].
pub const SWEEP_FIGURE_PX: (u32, u32) = (1200, 560);
/// Series longer than this (within the time window) are min/max decimated.
const MAX_POINTS: usize = 2400;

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
    /// by 5 % of its largest excursion from its initial value. Whole run if
    /// the demand never moves.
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

/// Time of the driver's event (see [`PlotOptions::around_event`]) [s].
pub fn event_time_s(trace: &RunTrace) -> Option<f64> {
    let first = trace.sensors.first()?.engine_torque_demand_nm;
    let span = trace
        .sensors
        .iter()
        .map(|s| (s.engine_torque_demand_nm - first).abs())
        .filter(|d| d.is_finite())
        .fold(0.0, f64::max);
    if span <= 1e-9 {
        return None;
    }
    trace
        .sensors
        .iter()
        .find(|s| (s.engine_torque_demand_nm - first).abs() >= 0.05 * span)
        .map(|s| time_s(&s.header))
}

fn time_s(h: &Header) -> f64 {
    h.sim_time_ns as f64 / 1e9
}

/// One panel of the run figure: a plant signal of the schema.
struct RunPanel {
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
    fn ylabel(&self) -> String {
        format!("{} [{}]", self.quantity, self.signal().unit)
    }
}

/// The paper's layout: (a) top left, (b) top right, (c) bottom left, (d) bottom right.
const RUN_PANELS: [RunPanel; 4] = [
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
const COLOURS: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
];

fn colour(i: usize) -> RGBColor {
    COLOURS[i % COLOURS.len()]
}

fn plot_err<E: fmt::Debug>(e: E) -> anyhow::Error {
    anyhow!("drawing figure: {e:?}")
}

/// Points of one series inside `[t0, t1]`, non-finite values dropped.
fn series(trace: &RunTrace, get: fn(&PlantState) -> f64, t0: f64, t1: f64) -> Vec<(f64, f64)> {
    trace
        .plant
        .iter()
        .map(|p| (time_s(&p.header), get(p)))
        .filter(|&(t, v)| t >= t0 && t <= t1 && v.is_finite())
        .collect()
}

/// Min/max decimation to about `max_points` points: per bucket the minimum
/// and maximum sample, in time order, so peaks survive.
fn decimate(points: Vec<(f64, f64)>, max_points: usize) -> Vec<(f64, f64)> {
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
fn padded_range(values: impl Iterator<Item = f64>) -> (f64, f64) {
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
fn without_unit(label: &str) -> &str {
    label
        .split_once(" [")
        .map_or(label, |(name, _)| name)
        .trim_end()
}

fn ensure_parent(path: &Path) -> anyhow::Result<()> {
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
fn draw_legend<'a, DB: DrawingBackend>(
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

// ---------------------------------------------------------------------------
// Tests
// ---------------------------------------------------------------------------

#[cfg(test)]
mod tests {
    use super::*;

    const TICKS: u64 = 400;

    fn hdr(tick: u64) -> Header {
        Header {
            session_id: 7,
            tick,
            sim_time_ns: tick * 1_000_000,
            plant_stamp_ns: 0,
            sent_ns: 0,
            ..Default::default()
        }
    }

    /// 400 ms of a synthetic tip-in at 100 ms with a decaying 8 Hz shuffle;
    /// `damped` shrinks the oscillation and dips the clamp force.
    fn synthetic(damped: bool) -> RunTrace {
        let mut t = RunTrace::default();
        let amp = if damped { 0.3 } else { 1.0 };
        let mut work = 0.0;
        for k in 0..TICKS {
            let time = k as f64 * 1e-3;
            let after = (time - 0.1).max(0.0);
            let on = if time >= 0.1 { 1.0 } else { 0.0 };
            let accel = on
                * (1.5
                    + amp
                        * 1.2
                        * (-after * 6.0).exp()
                        * (2.0 * std::f64::consts::PI * 8.0 * after).sin());
            let clamp = if damped && on > 0.0 && after < 0.15 {
                2500.0
            } else {
                4000.0
            };
            let torque =
                20.0 + on * 60.0 + amp * 15.0 * (-after * 5.0).exp() * (50.0 * after).sin() * on;
            if damped && on > 0.0 && after < 0.15 {
                work += 5.0;
            }
            t.plant.push(PlantState {
                header: hdr(k),
                vehicle_accel_mps2: accel,
                clutch_friction_torque_nm: torque,
                clutch_work_j: work,
                clamp_force_n: clamp,
                engine_speed_rad_s: 150.0 + k as f64 / 3.0,
                tire_slip: -1.0e-300,
                clutch_stuck: (k % 2) as u32,
                ..Default::default()
            });
            t.sensors.push(Sensors {
                header: hdr(k),
                engine_torque_demand_nm: 20.0 + 80.0 * on,
                gear: 2,
                ..Default::default()
            });
            t.actuator.push(ActuatorState {
                header: hdr(k),
                clamp_force_n: clamp,
                clamp_force_cmd_n: clamp,
                command_age_s: (k % 10) as f64 * 1e-3,
                ..Default::default()
            });
            if k % 10 == 0 {
                t.controller.push(ControllerState {
                    header: hdr(k),
                    gain: 600.0 + k as f64 / 3.0,
                    clamp_force_cmd_n: clamp,
                    mode: if on > 0.0 { 1 } else { 0 },
                    ..Default::default()
                });
                t.commands.push(ClutchCommand {
                    header: hdr(k),
                    clamp_force_cmd_n: clamp,
                    ..Default::default()
                });
            }
        }
        t
    }

    fn read_rows(path: &Path) -> Vec<Vec<String>> {
        std::fs::read_to_string(path)
            .unwrap()
            .lines()
            .map(|l| l.split(',').map(str::to_string).collect())
            .collect()
    }

    fn col(rows: &[Vec<String>], name: &str) -> usize {
        rows[0]
            .iter()
            .position(|h| h == name)
            .unwrap_or_else(|| panic!("no column {name:?} in {:?}", rows[0]))
    }

    #[test]
    fn csv_has_unit_headers_equal_columns_and_one_row_per_tick() {
        let dir = tempfile::tempdir().unwrap();
        let trace = synthetic(true);
        let paths = write_csv(&trace, dir.path()).unwrap();
        assert_eq!(
            paths,
            vec![dir.path().join(PLANT_CSV), dir.path().join(CONTROLLER_CSV)]
        );

        let plant = read_rows(&paths[0]);
        let n_cols = 2
            + signals::PLANT
                .iter()
                .map(|g| g.signals.len())
                .sum::<usize>()
            + signals::SENSORS.signals.len()
            + signals::ACTUATOR.signals.len();
        assert_eq!(plant.len() as u64, TICKS + 1, "header + one row per tick");
        assert!(
            plant.iter().all(|r| r.len() == n_cols),
            "every row has {n_cols} columns"
        );
        assert_eq!(plant[0][0], "time [s]");
        assert_eq!(plant[0][1], "tick [-]");
        for name in [
            "vehicle_accel [m/s²]",
            "clamp_force [N]",
            "clutch_friction_torque [Nm]",
            "clutch_work [J]",
            "engine_speed [rad/s]",
            "sensor_engine_torque_demand [Nm]",
            "sensor_gear [-]",
            "actuator_clamp_force [N]",
            "actuator_command_age [s]",
        ] {
            col(&plant, name);
        }
        assert_eq!(plant[0].join(","), plant_csv_header());
        // Every header cell is "name [unit]" and unique.
        let mut seen = std::collections::HashSet::new();
        for h in &plant[0] {
            assert!(h.ends_with(']') && h.contains(" ["), "{h:?}");
            assert!(seen.insert(h.clone()), "duplicate column {h:?}");
        }

        let ctrl = read_rows(&paths[1]);
        let n_ctrl = 2 + signals::CONTROLLER.signals.len() + signals::COMMAND.signals.len();
        assert_eq!(ctrl.len(), trace.controller.len() + 1);
        assert_eq!(ctrl.len() as u64, TICKS / 10 + 1);
        assert!(ctrl.iter().all(|r| r.len() == n_ctrl));
        assert_eq!(ctrl[0].join(","), controller_csv_header());
        col(&ctrl, "gain [Nm/(rad/s²)]");
        col(&ctrl, "cmd_clamp_force_cmd [N]");
        assert_eq!(ctrl[3][1], "20");
        assert_eq!(ctrl[3][0], "0.02");
    }

    #[test]
    fn csv_values_round_trip_exactly() {
        let dir = tempfile::tempdir().unwrap();
        let trace = synthetic(false);
        let paths = write_csv(&trace, dir.path()).unwrap();
        let rows = read_rows(&paths[0]);
        let (ia, ie, is, it, iw) = (
            col(&rows, "vehicle_accel [m/s²]"),
            col(&rows, "engine_speed [rad/s]"),
            col(&rows, "clutch_stuck [0/1]"),
            col(&rows, "tire_slip [-]"),
            col(&rows, "time [s]"),
        );
        for (k, p) in trace.plant.iter().enumerate() {
            let r = &rows[k + 1];
            assert_eq!(r[1], k.to_string());
            assert_eq!(
                r[ia].parse::<f64>().unwrap().to_bits(),
                p.vehicle_accel_mps2.to_bits(),
                "row {k}"
            );
            assert_eq!(
                r[ie].parse::<f64>().unwrap().to_bits(),
                p.engine_speed_rad_s.to_bits(),
                "row {k}"
            );
            assert_eq!(r[it].parse::<f64>().unwrap(), -1.0e-300);
            assert_eq!(r[is], p.clutch_stuck.to_string());
            assert_eq!(r[iw].parse::<f64>().unwrap(), k as f64 / 1000.0);
        }
        assert_eq!(rows[1 + 1][iw], "0.001");
        assert_eq!(rows[333 + 1][ie], (150.0 + 333.0 / 3.0_f64).to_string());
    }

    #[test]
    fn csv_leaves_missing_samples_empty() {
        let dir = tempfile::tempdir().unwrap();
        let mut trace = synthetic(false);
        trace.sensors.retain(|s| s.header.tick % 3 != 0);
        trace.actuator.truncate(100);
        let paths = write_csv(&trace, dir.path()).unwrap();
        let rows = read_rows(&paths[0]);
        assert_eq!(rows.len() as u64, TICKS + 1);
        assert!(rows.iter().all(|r| r.len() == rows[0].len()));
        let ig = col(&rows, "sensor_gear [-]");
        let ia = col(&rows, "actuator_clamp_force [N]");
        assert_eq!(rows[1 + 3][ig], "");
        assert_eq!(rows[1 + 4][ig], "2");
        assert_eq!(rows[1 + 99][ia], "4000");
        assert_eq!(rows[1 + 100][ia], "");
    }

    fn png_size(path: &Path) -> (u32, u32) {
        let b = std::fs::read(path).unwrap();
        assert!(b.len() > 1000, "PNG suspiciously small: {} bytes", b.len());
        assert_eq!(&b[..8], b"\x89PNG\r\n\x1a\n", "PNG signature");
        assert_eq!(&b[12..16], b"IHDR");
        let be = |o: usize| u32::from_be_bytes(b[o..o + 4].try_into().unwrap());
        (be(16), be(20))
    }

    #[test]
    fn run_figure_renders() {
        let dir = tempfile::tempdir().unwrap();
        let (none, ctrl) = (synthetic(false), synthetic(true));
        let path = dir.path().join("figs/tip_in.png");
        plot_run(
            &path,
            "tip-in: with vs without controller",
            &[("none", &none), ("gain-scheduled", &ctrl)],
            &PlotOptions::full(),
        )
        .unwrap();
        assert_eq!(png_size(&path), RUN_FIGURE_PX);

        let opts = PlotOptions::around_event(&none, 0.05, 0.2);
        assert_eq!(
            opts,
            PlotOptions {
                t_from_s: Some(0.1 - 0.05),
                t_to_s: Some(0.1 + 0.2)
            }
        );
        let path2 = dir.path().join("window.png");
        plot_run(&path2, "window", &[("none", &none)], &opts).unwrap();
        assert_eq!(png_size(&path2), RUN_FIGURE_PX);

        if let Ok(keep) = std::env::var("EXPORT_KEEP_PNG") {
            std::fs::copy(&path, Path::new(&keep).join("run.png")).unwrap();
        }
        assert!(plot_run(&path, "x", &[], &PlotOptions::full()).is_err());
        let bad = PlotOptions {
            t_from_s: Some(1.0),
            t_to_s: Some(0.5),
        };
        assert!(plot_run(&path, "x", &[("none", &none)], &bad).is_err());
    }

    #[test]
    fn sweep_figure_renders() {
        let dir = tempfile::tempdir().unwrap();
        let pts: Vec<(f64, f64, f64)> = [1200.0, 200.0, 600.0, 400.0, 800.0, 1000.0]
            .iter()
            .map(|&k| {
                (
                    k,
                    (k - 500.0f64).max(0.0) / 20.0,
                    4000.0 / (1.0 + k / 300.0),
                )
            })
            .chain([(1400.0, f64::NAN, 900.0)])
            .collect();
        let path = dir.path().join("gain_sweep.png");
        plot_sweep(
            &path,
            "fig. 20: constant-gain linear controller",
            "gain K [Nm/(rad/s²)]",
            &pts,
            ("overshoot [%]", "clutch work [J]"),
        )
        .unwrap();
        assert_eq!(png_size(&path), SWEEP_FIGURE_PX);
        if let Ok(keep) = std::env::var("EXPORT_KEEP_PNG") {
            std::fs::copy(&path, Path::new(&keep).join("sweep.png")).unwrap();
        }
        assert!(plot_sweep(&path, "x", "k", &[], ("a", "b")).is_err());
    }

    #[test]
    fn decimation_keeps_extremes_and_bounds_size() {
        let pts: Vec<(f64, f64)> = (0..10_000)
            .map(|i| (i as f64, if i == 4321 { 99.0 } else { (i as f64).sin() }))
            .collect();
        let d = decimate(pts.clone(), 1000);
        assert!(d.len() <= 1002 && d.len() >= 500, "{}", d.len());
        assert!(d.contains(&(4321.0, 99.0)));
        assert!(d.windows(2).all(|w| w[0].0 < w[1].0), "time order");
        assert_eq!(decimate(pts[..10].to_vec(), 1000), pts[..10].to_vec());
    }

    #[test]
    fn ranges_are_never_empty() {
        assert_eq!(padded_range([].into_iter()), (0.0, 1.0));
        let (a, b) = padded_range([4000.0, 4000.0].into_iter());
        assert!(a < 4000.0 && b > 4000.0);
        let (a, b) = padded_range([0.0, f64::NAN, 10.0].into_iter());
        assert!(a < 0.0 && b > 10.0);
    }

    #[test]
    fn run_panels_name_schema_signals() {
        let labels: Vec<String> = RUN_PANELS.iter().map(RunPanel::ylabel).collect();
        assert_eq!(labels[0], "acceleration [m/s²]");
        assert_eq!(labels[3], "clamp force [N]");
    }

    #[test]
    fn captions_drop_units() {
        assert_eq!(without_unit("clutch work [J]"), "clutch work");
        assert_eq!(without_unit("gain K [Nm/(rad/s²)]"), "gain K");
        assert_eq!(without_unit("gain"), "gain");
    }

    #[test]
    fn font_is_found() {
        let p = ensure_font().unwrap();
        assert!(p.exists());
    }
}
