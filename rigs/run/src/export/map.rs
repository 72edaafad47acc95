//! The pass/fail map of a tolerance boundary (`rig search --boundary`):
//! 1-D, the robustness margin against the knob, failures in red, the
//! boundary as a vertical line; 2-D, one cell per grid point (green passes,
//! shaded by margin; red failures), the bisected boundary along the second
//! knob as a cross per column and along the first as a dashed line.

use std::path::Path;

use anyhow::bail;
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;

use super::font::{ensure_font, FAMILY};
use super::plot::{ensure_parent, padded_range, plot_err};

/// Size of the map [px].
pub const MAP_FIGURE_PX: (u32, u32) = (1000, 760);

const PASS: RGBColor = RGBColor(46, 139, 87);
const FAIL: RGBColor = RGBColor(200, 40, 40);

type Chart<'a, 'b> =
    ChartContext<'a, BitMapBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// The series labels, upper right, on a white box.
fn legend<'a>(chart: &mut Chart<'a, 'a>) -> anyhow::Result<()> {
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font((FAMILY, 15))
        .draw()
        .map_err(plot_err)?;
    Ok(())
}

/// One grid point: (x, y or None for 1-D, margin, fails).
pub type MapCell = (f64, Option<f64>, f64, bool);

/// Draws the map. `boundary`: (x, last passing y) for 2-D; (last passing
/// x, NaN) for 1-D. `x_edge` (2-D): the last passing x with y at nominal.
pub fn plot_map(
    path: &Path,
    title: &str,
    labels: (&str, &str),
    cells: &[MapCell],
    boundary: &[(f64, f64)],
    x_edge: Option<f64>,
) -> anyhow::Result<()> {
    if cells.is_empty() {
        bail!("plot_map: no cells");
    }
    ensure_font()?;
    ensure_parent(path)?;
    let root = BitMapBackend::new(path, MAP_FIGURE_PX).into_drawing_area();
    root.fill(&WHITE).map_err(plot_err)?;
    let root = root.titled(title, (FAMILY, 24)).map_err(plot_err)?;
    let (x0, x1) = padded_range(cells.iter().map(|c| c.0));
    if cells[0].1.is_none() {
        one_knob_map(&root, (x0, x1), labels, cells, boundary)?;
    } else {
        two_knob_map(&root, (x0, x1), labels, cells, boundary, x_edge)?;
    }
    root.present().map_err(plot_err)?;
    Ok(())
}

/// One knob: the margin against it, pass and fail points, the bisected edges.
fn one_knob_map(
    root: &DrawingArea<BitMapBackend<'_>, Shift>,
    (x0, x1): (f64, f64),
    labels: (&str, &str),
    cells: &[MapCell],
    boundary: &[(f64, f64)],
) -> anyhow::Result<()> {
    let (y0, y1) = padded_range(cells.iter().map(|c| c.2).chain([0.0]));
    let mut chart = ChartBuilder::on(root)
        .margin(16)
        .x_label_area_size(52)
        .y_label_area_size(84)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(plot_err)?;
    chart
        .configure_mesh()
        .x_desc(labels.0)
        .y_desc(labels.1)
        .label_style((FAMILY, 15))
        .axis_desc_style((FAMILY, 17))
        .light_line_style(RGBColor(240, 240, 240))
        .draw()
        .map_err(plot_err)?;
    chart
        .draw_series(LineSeries::new(
            [(x0, 0.0), (x1, 0.0)],
            BLACK.stroke_width(1),
        ))
        .map_err(plot_err)?;
    chart
        .draw_series(LineSeries::new(
            cells.iter().map(|c| (c.0, c.2)),
            RGBColor(120, 120, 120).stroke_width(1),
        ))
        .map_err(plot_err)?;
    chart
        .draw_series(cells.iter().map(|c| {
            Circle::new(
                (c.0, c.2),
                5,
                if c.3 { FAIL.filled() } else { PASS.filled() },
            )
        }))
        .map_err(plot_err)?;
    for (x, _) in boundary.iter().filter(|b| b.0.is_finite()) {
        chart
            .draw_series(DashedLineSeries::new(
                [(*x, y0), (*x, y1)],
                6,
                4,
                BLUE.stroke_width(2),
            ))
            .map_err(plot_err)?
            .label(format!("last pass {x:.3}"))
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], BLUE));
    }
    legend(&mut chart)?;
    Ok(())
}

/// Two knobs: a grid of cells coloured by margin, the bisected boundary.
fn two_knob_map(
    root: &DrawingArea<BitMapBackend<'_>, Shift>,
    (x0, x1): (f64, f64),
    labels: (&str, &str),
    cells: &[MapCell],
    boundary: &[(f64, f64)],
    x_edge: Option<f64>,
) -> anyhow::Result<()> {
    let ys: Vec<f64> = cells.iter().filter_map(|c| c.1).collect();
    let (y0, y1) = padded_range(ys.iter().copied());
    let half = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v.dedup();
        if v.len() > 1 {
            0.5 * (v[1] - v[0])
        } else {
            0.5
        }
    };
    let hx = half(&mut cells.iter().map(|c| c.0).collect());
    let hy = half(&mut ys.clone());
    let best = cells
        .iter()
        .map(|c| c.2)
        .filter(|m| m.is_finite())
        .fold(0.0_f64, f64::max)
        .max(1e-12);
    let mut chart = ChartBuilder::on(root)
        .margin(16)
        .x_label_area_size(52)
        .y_label_area_size(84)
        // A band above the cells for the legend, so it hides none of them.
        .build_cartesian_2d(
            x0 - hx..x1 + hx,
            y0 - hy..y1 + hy + 0.3 * (y1 - y0 + 2.0 * hy),
        )
        .map_err(plot_err)?;
    chart
        .configure_mesh()
        .x_desc(labels.0)
        .y_desc(labels.1)
        .label_style((FAMILY, 15))
        .axis_desc_style((FAMILY, 17))
        .disable_mesh()
        .draw()
        .map_err(plot_err)?;
    chart
        .draw_series(cells.iter().map(|c| {
            let y = c.1.unwrap_or(f64::NAN);
            let colour = if c.3 {
                FAIL.mix(0.85)
            } else {
                // Deeper green the further inside the bounds.
                PASS.mix(0.25 + 0.6 * (c.2 / best).clamp(0.0, 1.0))
            };
            Rectangle::new([(c.0 - hx, y - hy), (c.0 + hx, y + hy)], colour.filled())
        }))
        .map_err(plot_err)?;
    // The legend of the cells, then the bisected boundaries.
    for (label, colour) in [
        ("passes (deeper: larger margin)", PASS.mix(0.7)),
        ("fails", FAIL.mix(0.85)),
    ] {
        chart
            .draw_series(std::iter::empty::<Rectangle<(f64, f64)>>())
            .map_err(plot_err)?
            .label(label)
            .legend(move |(x, y)| Rectangle::new([(x, y - 6), (x + 18, y + 6)], colour.filled()));
    }
    chart
        .draw_series(
            boundary
                .iter()
                .filter(|b| b.0.is_finite() && b.1.is_finite())
                .map(|b| Cross::new(*b, 7, BLUE.stroke_width(3))),
        )
        .map_err(plot_err)?
        .label(format!("last pass along {} (bisected)", labels.1))
        .legend(|(x, y)| Cross::new((x + 9, y), 6, BLUE.stroke_width(3)));
    if let Some(x) = x_edge.filter(|x| x.is_finite()) {
        chart
            .draw_series(DashedLineSeries::new(
                [(x, y0 - hy), (x, y1 + hy)],
                8,
                5,
                BLACK.stroke_width(2),
            ))
            .map_err(plot_err)?
            .label(format!(
                "last pass along {} (bisected, the other at nominal)",
                labels.0
            ))
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], BLACK.stroke_width(2)));
    }
    legend(&mut chart)?;
    Ok(())
}
