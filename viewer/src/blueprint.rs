//! The layout the Rerun viewer opens a clutch-hil recording with.
//!
//! Built with the SDK's blueprint API (tabs, grids, time-series views), plus
//! three properties of a time-series view that the Rust API of 0.36 cannot
//! set (its setters are crate-private), logged by [`send`] into the same
//! blueprint store, at the paths the viewer reads them from
//! (`view/<view id>/<archetype>`):
//! - `TimeAxis`: the `sim_time` window the panel opens on (the run's event,
//!   [`crate::event`]); scrolling out shows the whole run, which is loaded;
//! - `ScalarAxis`: the value range of that window;
//! - `PlotLegend`: the corner of the legend, one its entries cover no curve
//!   in ([`place`]).
//!
//! Why the paper figures plot copies (`/figures/<figure>/<group>`,
//! [`Figure::entity`]): a Rerun legend lists every series of every entity in
//! the view (a hidden one greyed out), and the view of a signal group would
//! list all of its signals. The copies hold just what the figure plots, under
//! the schema's series names with their units; [`crate::TraceWriter`] writes
//! them, and [`crate::read_trace`] leaves them out.

use rerun::blueprint::{
    Blueprint, BlueprintActivation, ContainerLike, Grid, Tabs, TimePanel, TimeSeriesView,
};
use rerun::external::re_sdk_types::blueprint::archetypes::{PlotLegend, ScalarAxis, TimeAxis};
use rerun::external::re_sdk_types::blueprint::components::{Corner2D, LinkAxis};
use rerun::external::re_sdk_types::datatypes::{TimeInt, TimeRange, TimeRangeBoundary};
use rerun::log::LogMsg;
use rerun::{AsComponents, EntityPath, RecordingStream, RecordingStreamBuilder, StoreKind};

use hil_core::signals::{self, strip_unit, AnyGroup};

use crate::error::TraceError;
use hil_core::signals::timeline::SIM_TIME;

/// Rerun application id of every clutch-hil recording. Here because the
/// viewer applies a blueprint to the recordings of its application id.
pub const APP_ID: &str = "clutch-hil";

/// Prefix of the paper figures' copies of their series.
pub const FIGURES: &str = "/figures";

/// One panel of the paper-figures tab: a quantity and the series of each
/// signal group that show it.
pub struct Figure {
    /// What the panel shows, e.g. `"Vehicle acceleration"`; the title adds
    /// the unit of its series from the schema.
    pub quantity: &'static str,
    /// Path segment of its entities, e.g. `"vehicle_acceleration"`.
    pub slug: &'static str,
    /// Per signal group, the bare names of the series it plots.
    pub parts: Vec<(&'static dyn AnyGroup, &'static [&'static str])>,
}

/// The schema's series names of `group` that `wanted` names, with their
/// column index; panics on a name the schema does not have (the release
/// test `the_paper_figures_name_schema_series_in_their_titles_unit` checks
/// every one).
fn columns(group: &dyn AnyGroup, wanted: &[&str]) -> Vec<(usize, &'static str)> {
    let series = group.series_names();
    wanted
        .iter()
        .map(|w| {
            series
                .iter()
                .position(|s| s == w || strip_unit(s) == *w)
                .map(|i| (i, series[i]))
                .unwrap_or_else(|| panic!("{}: no series {w}", group.entity()))
        })
        .collect()
}

/// `"clamp_force [N]"` → `"N"`.
pub fn unit_of(series: &str) -> Option<&str> {
    series.rsplit_once(" [")?.1.strip_suffix(']')
}

impl Figure {
    /// Column indices in its group of the series of each part.
    pub fn columns(&self) -> Vec<Vec<usize>> {
        self.parts
            .iter()
            .map(|(g, w)| columns(*g, w).into_iter().map(|c| c.0).collect())
            .collect()
    }

    /// Unit of its first series in the schema.
    pub fn unit(&self) -> &'static str {
        let (group, wanted) = &self.parts[0];
        let series = columns(*group, &wanted[..1])[0].1;
        unit_of(series).unwrap_or("-")
    }

    /// `"Vehicle acceleration [m/s²]"`.
    pub fn title(&self) -> String {
        format!("{} [{}]", self.quantity, self.unit())
    }

    /// The entity of its copy of `group`'s series, e.g.
    /// `/figures/vehicle_acceleration/controller`.
    pub fn entity(&self, group: &dyn AnyGroup) -> String {
        format!(
            "{FIGURES}/{}/{}",
            self.slug,
            group.entity().trim_start_matches('/')
        )
    }

    /// Legend labels per part: the schema's series name (with its unit),
    /// with the group in front where two parts plot the same name.
    pub fn labels(&self) -> Vec<Vec<String>> {
        let names: Vec<Vec<&'static str>> = self
            .parts
            .iter()
            .map(|(g, w)| columns(*g, w).into_iter().map(|c| c.1).collect())
            .collect();
        let count = |s: &str| names.iter().flatten().filter(|n| **n == s).count();
        self.parts
            .iter()
            .zip(&names)
            .map(|((g, _), ns)| {
                ns.iter()
                    .map(|n| match count(n) {
                        1 => (*n).to_owned(),
                        _ => format!("{}: {n}", g.entity().trim_start_matches('/')),
                    })
                    .collect()
            })
            .collect()
    }
}

/// The paper-layout figures: vehicle acceleration, clutch torque, clutch
/// wear (friction work and slip angle), clamp force and slip speed.
pub fn paper_figures() -> Vec<Figure> {
    use signals::{ACTUATOR, CLUTCH, CONTROLLER, ENGINE, VEHICLE};
    let figure = |quantity, slug, parts| Figure {
        quantity,
        slug,
        parts,
    };
    vec![
        figure(
            "Vehicle acceleration",
            "vehicle_acceleration",
            vec![
                (&VEHICLE, &["vehicle_accel"]),
                (&CONTROLLER, &["desired_accel", "measured_accel"]),
            ],
        ),
        figure(
            "Clutch torque",
            "clutch_torque",
            vec![
                (&CLUTCH, &["clutch_friction_torque", "clutch_capacity"]),
                (&CONTROLLER, &["clutch_torque_limit"]),
                (&ENGINE, &["engine_torque"]),
            ],
        ),
        figure(
            "Clutch wear: friction work",
            "clutch_work",
            vec![(&CLUTCH, &["clutch_work"])],
        ),
        figure(
            "Clutch wear: slip angle",
            "clutch_slip_angle",
            vec![(&CLUTCH, &["clutch_slip_angle"])],
        ),
        figure(
            "Clamp force",
            "clamp_force",
            vec![
                (&ACTUATOR, &["clamp_force", "clamp_force_cmd"]),
                (&CLUTCH, &["clamp_force"]),
            ],
        ),
        figure(
            "Clutch slip speed",
            "clutch_slip_speed",
            vec![(&CLUTCH, &["clutch_slip_speed"])],
        ),
    ]
}

/// Where a panel opens: its time window, value range and legend corner.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Placement {
    /// `sim_time` window [ns]; `None`: the whole run.
    pub window_ns: Option<(i64, i64)>,
    /// Value range of the y axis (in the window).
    pub y_range: (f64, f64),
    pub corner: Corner2D,
}

/// What a panel plots near a time: from `t0_ns` to `t1_ns` its series stay
/// within `lo..=hi` (a sample: `t0 == t1`, `lo == hi`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Span {
    pub t0_ns: i64,
    pub t1_ns: i64,
    pub lo: f64,
    pub hi: f64,
}

/// Plot area of a paper-figure panel [points]: the tab's 2×3 grid in a
/// 1600×1000 window (the README's screenshot size) leaves about this much.
pub const PANEL_POINTS: (f64, f64) = (560.0, 190.0);
/// Legend entry height and text width per character [points] (Rerun's
/// default font), and the legend's frame.
const ENTRY_POINTS: f64 = 20.0;
const CHAR_POINTS: f64 = 7.5;
const FRAME_POINTS: f64 = 36.0;

/// Room kept free around the legend [points].
const MARGIN_POINTS: f64 = 12.0;

/// Legend size (with [`MARGIN_POINTS`] around it) as fractions
/// `(width, height)` of a [`PANEL_POINTS`] plot.
pub fn legend_fraction(labels: &[String]) -> (f64, f64) {
    let chars = labels.iter().map(|l| l.chars().count()).max().unwrap_or(0);
    let w = (chars as f64 * CHAR_POINTS + FRAME_POINTS + MARGIN_POINTS) / PANEL_POINTS.0;
    let h = (labels.len() as f64 * ENTRY_POINTS + 12.0 + MARGIN_POINTS) / PANEL_POINTS.1;
    (w.min(0.9), h.min(0.9))
}

/// The corners in the order they are tried.
pub const CORNERS: [Corner2D; 4] = [
    Corner2D::RightTop,
    Corner2D::LeftTop,
    Corner2D::RightBottom,
    Corner2D::LeftBottom,
];

/// The legend's box in data coordinates: `(t0, t1, y0, y1)`.
pub fn legend_box(p: &Placement, x: (i64, i64), labels: &[String]) -> (f64, f64, f64, f64) {
    let (w, h) = legend_fraction(labels);
    let (xa, xb) = (x.0 as f64, x.1 as f64);
    let (ya, yb) = p.y_range;
    let (bw, bh) = (w * (xb - xa), h * (yb - ya));
    let left = matches!(p.corner, Corner2D::LeftTop | Corner2D::LeftBottom);
    let top = matches!(p.corner, Corner2D::LeftTop | Corner2D::RightTop);
    let (t0, t1) = if left { (xa, xa + bw) } else { (xb - bw, xb) };
    let (y0, y1) = if top { (yb - bh, yb) } else { (ya, ya + bh) };
    (t0, t1, y0, y1)
}

/// How many of `spans` reach into the legend of `p`.
pub fn covered(p: &Placement, x: (i64, i64), labels: &[String], spans: &[Span]) -> usize {
    let (t0, t1, y0, y1) = legend_box(p, x, labels);
    spans
        .iter()
        .filter(|s| (s.t1_ns as f64) >= t0 && (s.t0_ns as f64) <= t1 && s.hi >= y0 && s.lo <= y1)
        .count()
}

/// Opens a panel on `window_ns` (or all of `spans`) with its values 5 %
/// inside the y range, and the legend in the first corner (of [`CORNERS`])
/// where it covers no curve; where every corner would, the y range grows
/// upwards until the top right one is free.
pub fn place(spans: &[Span], window_ns: Option<(i64, i64)>, labels: &[String]) -> Placement {
    let inside: Vec<Span> = spans
        .iter()
        .copied()
        .filter(|s| s.lo.is_finite() && s.hi.is_finite())
        .filter(|s| window_ns.is_none_or(|(a, b)| s.t1_ns >= a && s.t0_ns <= b))
        .collect();
    let x = window_ns.unwrap_or_else(|| {
        let a = inside.iter().map(|s| s.t0_ns).min().unwrap_or(0);
        let b = inside.iter().map(|s| s.t1_ns).max().unwrap_or(1);
        (a, b.max(a + 1))
    });
    let lo = inside.iter().map(|s| s.lo).fold(f64::INFINITY, f64::min);
    let hi = inside
        .iter()
        .map(|s| s.hi)
        .fold(f64::NEG_INFINITY, f64::max);
    let (lo, hi) = if lo.is_finite() { (lo, hi) } else { (0.0, 1.0) };
    let span = hi - lo;
    let pad = if span > 1e-9 * hi.abs().max(lo.abs()).max(1e-12) {
        0.05 * span
    } else {
        0.1 * hi.abs().max(1.0)
    };
    let mut p = Placement {
        window_ns,
        y_range: (lo - pad, hi + pad),
        corner: Corner2D::RightTop,
    };
    for corner in CORNERS {
        let q = Placement { corner, ..p };
        if covered(&q, x, labels, &inside) == 0 {
            return q;
        }
    }
    // Headroom: the data's top stays below the legend's bottom edge.
    let (_, h) = legend_fraction(labels);
    let y0 = p.y_range.0;
    let top = hi + pad * 0.5;
    p.y_range.1 = (top - h * y0) / (1.0 - h);
    p
}

/// A blueprint and the view properties logged beside it (entity path in
/// the blueprint store, the property's components).
pub struct Layout {
    pub blueprint: Blueprint,
    pub properties: Vec<(EntityPath, Vec<rerun::SerializedComponentBatch>)>,
}

/// The properties of a view that opens as `p` says.
pub fn view_properties(
    view: &EntityPath,
    p: &Placement,
) -> Vec<(EntityPath, Vec<rerun::SerializedComponentBatch>)> {
    let at = |name: &str| EntityPath::from(format!("{view}/{name}"));
    let mut out = vec![
        (
            at("PlotLegend"),
            PlotLegend::new()
                .with_corner(p.corner)
                .with_visible(true)
                .as_serialized_batches(),
        ),
        (
            at("ScalarAxis"),
            ScalarAxis::new()
                .with_range(rerun::components::Range1D::new(p.y_range.0, p.y_range.1))
                .as_serialized_batches(),
        ),
    ];
    if let Some((t0, t1)) = p.window_ns {
        let range = TimeRange {
            start: TimeRangeBoundary::Absolute(TimeInt(t0)),
            end: TimeRangeBoundary::Absolute(TimeInt(t1)),
        };
        out.push((
            at("TimeAxis"),
            TimeAxis::new()
                .with_link(LinkAxis::Independent)
                .with_view_range(
                    rerun::external::re_sdk_types::blueprint::components::TimeRange(range),
                )
                .as_serialized_batches(),
        ));
    }
    out
}

/// A time-series view as a container entry, and its blueprint path.
pub fn view_with_path(view: TimeSeriesView) -> (ContainerLike, EntityPath) {
    let c: ContainerLike = view.into();
    let path = match &c {
        ContainerLike::View(v) => v.blueprint_path(),
        _ => unreachable!("a TimeSeriesView is a view"),
    };
    (c, path)
}

/// Opens on `sim_time` (not `tick` or a process's own timeline) with the
/// cursor at the end.
pub fn time_panel() -> TimePanel {
    TimePanel::new()
        .with_timeline(SIM_TIME)
        .with_play_state(rerun::blueprint::components::PlayState::Following)
}

/// The layout of `trace.rrd`: the paper figures in the first tab (each at
/// its placement, if known), every signal group in its own plot in a
/// second, timing in a third. `copies`: the figures plot their copies
/// ([`Figure::entity`]); without them, their signal groups' entities.
pub fn trace_layout(placements: Option<&[Placement]>, copies: bool) -> Layout {
    let mut properties = Vec::new();
    let paper: Vec<ContainerLike> = paper_figures()
        .iter()
        .enumerate()
        .map(|(i, fig)| {
            let view = if copies {
                TimeSeriesView::new(fig.title())
                    .with_origin(FIGURES)
                    .with_contents(fig.parts.iter().map(|(g, _)| fig.entity(*g)))
            } else {
                TimeSeriesView::new(fig.title())
                    .with_origin("/")
                    .with_contents(fig.parts.iter().map(|(g, _)| g.entity().to_owned()))
            };
            let (c, path) = view_with_path(view);
            if let Some(p) = placements.and_then(|p| p.get(i)) {
                properties.extend(view_properties(&path, p));
            }
            c
        })
        .collect();
    let paper = Grid::new(paper)
        .with_grid_columns(2)
        .with_name("Paper figures");
    let all = Grid::new(signals::fixed_groups().iter().map(|g| {
        TimeSeriesView::new(g.entity().trim_start_matches('/'))
            .with_origin(g.entity())
            .into()
    }))
    .with_grid_columns(2)
    .with_name("All signals");
    let timing = TimeSeriesView::new("Timing").with_origin(signals::TIMING.entity);
    Layout {
        blueprint: Blueprint::new(Tabs::new([paper.into(), all.into(), timing.into()]))
            .with_time_panel(time_panel()),
        properties,
    }
}

fn bp_err<E: std::fmt::Display>(what: &'static str) -> impl FnOnce(E) -> TraceError {
    move |e| TraceError::Log {
        what,
        entity: "the blueprint".into(),
        reason: e.to_string(),
    }
}

/// Sends `layout` through `rec` as the recording's blueprint, made active
/// and default (a later one replaces an earlier one): the SDK's messages of
/// the blueprint, then its view properties into the same blueprint store,
/// then the activation.
pub fn send(rec: &RecordingStream, layout: &Layout) -> Result<(), TraceError> {
    let (mem, storage) = RecordingStreamBuilder::new(APP_ID)
        .enabled(true)
        .memory()
        .map_err(bp_err("making"))?;
    layout
        .blueprint
        .send(
            &mem,
            BlueprintActivation {
                make_active: true,
                make_default: true,
            },
        )
        .map_err(bp_err("making"))?;
    mem.flush_blocking().map_err(bp_err("making"))?;
    let mut msgs = Vec::new();
    let mut activation = None;
    for msg in storage.take() {
        match msg {
            LogMsg::BlueprintActivationCommand(cmd) => activation = Some(cmd),
            m if m.store_id().kind() == StoreKind::Blueprint => msgs.push(m),
            _ => {}
        }
    }
    let activation = activation.ok_or_else(|| bp_err("making")("no activation command"))?;
    if !layout.properties.is_empty() {
        let (props, storage) = RecordingStreamBuilder::new(APP_ID)
            .recording_id(activation.blueprint_id.recording_id().clone())
            .blueprint()
            .enabled(true)
            .memory()
            .map_err(bp_err("view properties"))?;
        props.set_log_time_enabled(false);
        props.set_log_tick_enabled(false);
        props.set_time_sequence("blueprint", 0);
        for (path, batches) in &layout.properties {
            props
                .log_serialized_batches(path.clone(), false, batches.iter().cloned())
                .map_err(bp_err("view properties"))?;
        }
        props.flush_blocking().map_err(bp_err("view properties"))?;
        msgs.extend(
            storage
                .take()
                .into_iter()
                .filter(|m| matches!(m, LogMsg::ArrowMsg(..))),
        );
    }
    rec.send_blueprint(msgs, activation);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spans(points: &[(i64, f64)]) -> Vec<Span> {
        points
            .iter()
            .map(|&(t, v)| Span {
                t0_ns: t,
                t1_ns: t,
                lo: v,
                hi: v,
            })
            .collect()
    }

    #[test]
    fn the_legend_goes_where_no_curve_is() {
        let labels = vec!["vehicle_accel [m/s²]".to_owned()];
        // A step up at 5 s: the top left is empty, the top right is not.
        let step: Vec<(i64, f64)> = (0..1000)
            .map(|k| (k * 10_000_000, if k < 500 { 0.0 } else { 2.0 }))
            .collect();
        let p = place(&spans(&step), None, &labels);
        assert_eq!(p.corner, Corner2D::LeftTop);
        assert_eq!(covered(&p, (0, 9_990_000_000), &labels, &spans(&step)), 0);
        // Within a window the same rule holds on the window's data.
        let w = Some((3_000_000_000, 7_000_000_000));
        let p = place(&spans(&step), w, &labels);
        assert_eq!(p.window_ns, w);
        assert_eq!(p.corner, Corner2D::LeftTop);
    }

    #[test]
    fn with_every_corner_taken_the_range_grows_until_one_is_free() {
        let labels = vec!["clutch_slip_speed [rad/s]".to_owned()];
        // A square wave fills all four corners.
        let sq: Vec<(i64, f64)> = (0..1000)
            .map(|k| (k * 1_000_000, if (k / 50) % 2 == 0 { -1.0 } else { 1.0 }))
            .collect();
        let s = spans(&sq);
        let p = place(&s, None, &labels);
        assert!(p.y_range.1 > 1.2, "{p:?}");
        assert_eq!(covered(&p, (0, 999_000_000), &labels, &s), 0);
        assert!(p.y_range.0 < -1.0);
    }

    #[test]
    fn labels_name_the_group_only_where_two_parts_plot_the_same_name() {
        let figs = paper_figures();
        let clamp = figs.iter().find(|f| f.slug == "clamp_force").unwrap();
        assert_eq!(
            clamp.labels(),
            vec![
                vec![
                    "actuator: clamp_force [N]".to_owned(),
                    "clamp_force_cmd [N]".to_owned()
                ],
                vec!["clutch: clamp_force [N]".to_owned()],
            ]
        );
        assert_eq!(clamp.title(), "Clamp force [N]");
        assert_eq!(
            clamp.entity(&signals::ACTUATOR),
            "/figures/clamp_force/actuator"
        );
    }

    #[test]
    fn the_paper_figures_name_schema_series_in_their_titles_unit() {
        for fig in paper_figures() {
            let title = fig.title();
            let unit = unit_of(&title).unwrap_or_else(|| panic!("{title}: no [unit]"));
            for (group, wanted) in &fig.parts {
                let series = group.series_names();
                for w in *wanted {
                    let hits: Vec<&str> = series
                        .iter()
                        .copied()
                        .filter(|s| *s == *w || strip_unit(s) == *w)
                        .collect();
                    assert_eq!(
                        hits.len(),
                        1,
                        "{title}: {w} in {}: {series:?}",
                        group.entity()
                    );
                    assert_eq!(
                        hits[0],
                        format!("{w} [{unit}]"),
                        "{title}: the unit of {w} in {}",
                        group.entity()
                    );
                }
            }
        }
    }
}
