//! The figures of `rig bench` (issue 13): the wake-up latency histogram of
//! every realtime process against the bare loop (and cyclictest), log count
//! over µs the way cyclictest results are usually plotted, and a timeline of
//! every cycle's wake-up lateness with the missed deadlines marked.

use std::path::Path;

use anyhow::anyhow;
use hil_bus::rt::WakeLog;
use plotters::prelude::*;

use crate::bench::HistogramUs;

const FAMILY: &str = "sans-serif";
const COLOURS: [RGBColor; 6] = [
    RGBColor(127, 127, 127),
    RGBColor(0, 0, 0),
    RGBColor(31, 119, 180),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
];
const MISS: RGBColor = RGBColor(214, 39, 40);

fn plot_err<E: std::fmt::Debug>(e: E) -> anyhow::Error {
    anyhow!("drawing figure: {e:?}")
}

/// Writes a PNG with one line per series: count per bin over the wake-up
/// lateness [µs], both axes logarithmic (20 bins per decade), so the
/// typical microseconds and the rare multi-millisecond stalls of a VM show
/// in one picture. Input buckets are 1 µs wide; each counts at its centre.
pub fn plot_latency_histograms(
    path: &Path,
    title: &str,
    series: &[(String, &HistogramUs)],
) -> anyhow::Result<()> {
    rig_run::export::ensure_font()?;
    let series: Vec<&(String, &HistogramUs)> =
        series.iter().filter(|(_, h)| !h.is_empty()).collect();
    if series.is_empty() {
        anyhow::bail!("latency histogram: nothing measured");
    }
    const PER_DECADE: f64 = 20.0;
    const X_MIN: f64 = 0.5;
    let bin_of = |us: f64| ((us.max(X_MIN) / X_MIN).log10() * PER_DECADE).floor() as i64;
    let centre_of = |bin: i64| X_MIN * 10f64.powf((bin as f64 + 0.5) / PER_DECADE);
    let x_max = series
        .iter()
        .filter_map(|(_, h)| h.last())
        .map(|b| b[0] as f64 + 1.0)
        .fold(10.0, f64::max)
        * 1.5;
    let binned: Vec<(String, Vec<(f64, f64)>)> = series
        .iter()
        .map(|(label, h)| {
            let mut bins = std::collections::BTreeMap::<i64, u64>::new();
            for b in h.iter() {
                *bins.entry(bin_of(b[0] as f64 + 0.5)).or_default() += b[1];
            }
            (
                label.clone(),
                bins.into_iter()
                    .map(|(k, n)| (centre_of(k), n as f64))
                    .collect(),
            )
        })
        .collect();
    let y_max = binned
        .iter()
        .flat_map(|(_, p)| p.iter().map(|p| p.1))
        .fold(1.0, f64::max)
        * 2.0;

    let root = BitMapBackend::new(path, (1200, 700)).into_drawing_area();
    root.fill(&WHITE).map_err(plot_err)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, (FAMILY, 24))
        .margin(16)
        .x_label_area_size(50)
        .y_label_area_size(70)
        .build_cartesian_2d((X_MIN..x_max).log_scale(), (0.5f64..y_max).log_scale())
        .map_err(plot_err)?;
    chart
        .configure_mesh()
        .x_desc("wake-up lateness [µs] (log, 20 bins per decade)")
        .y_desc("cycles per bin (log)")
        .x_label_formatter(&|x| format!("{x:.0}"))
        .y_label_formatter(&|y| format!("{y:.0}"))
        .label_style((FAMILY, 14))
        .axis_desc_style((FAMILY, 16))
        .light_line_style(RGBColor(240, 240, 240))
        .draw()
        .map_err(plot_err)?;
    for (i, (label, pts)) in binned.into_iter().enumerate() {
        let c = COLOURS[i % COLOURS.len()];
        chart
            .draw_series(pts.iter().map(|&p| Circle::new(p, 3, c.filled())))
            .map_err(plot_err)?;
        chart
            .draw_series(LineSeries::new(pts, c.stroke_width(2)))
            .map_err(plot_err)?
            .label(label)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], c.stroke_width(3)));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .label_font((FAMILY, 16))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .map_err(plot_err)?;
    root.present().map_err(plot_err)?;
    Ok(())
}

/// Writes a PNG with one panel per loop: the wake-up lateness of every cycle
/// over time (log scale; the largest of each group of cycles that share a
/// pixel column is drawn), and each missed deadline as a red cross.
pub fn plot_wake_timelines(
    path: &Path,
    title: &str,
    panels: &[(String, &WakeLog, u64)],
) -> anyhow::Result<()> {
    rig_run::export::ensure_font()?;
    let panels: Vec<&(String, &WakeLog, u64)> =
        panels.iter().filter(|(_, l, _)| !l.is_empty()).collect();
    if panels.is_empty() {
        anyhow::bail!("wake timeline: nothing recorded");
    }
    let root = BitMapBackend::new(path, (1400, 260 * panels.len() as u32 + 60)).into_drawing_area();
    root.fill(&WHITE).map_err(plot_err)?;
    let root = root.titled(title, (FAMILY, 24)).map_err(plot_err)?;
    let y_max = panels
        .iter()
        .flat_map(|(_, l, _)| l.wake_late_us.iter())
        .fold(10.0f32, |a, &b| a.max(b)) as f64
        * 2.0;
    for (area, (label, log, period_ns)) in root
        .split_evenly((panels.len(), 1))
        .iter()
        .zip(panels.iter())
    {
        let first = log.cycle[0];
        let t = |k: u64| (k - first) as f64 * *period_ns as f64 * 1e-9;
        let t_max = t(*log.cycle.last().unwrap_or(&first)).max(1e-3);
        let misses: Vec<(f64, f64)> = (0..log.len())
            .filter(|&i| log.missed[i] > 0)
            .map(|i| (t(log.cycle[i]), (log.wake_late_us[i] as f64).max(0.1)))
            .collect();
        let n_missed: u64 = log.missed.iter().map(|&m| m as u64).sum();
        let per_col = (log.len() / 1300).max(1);
        let pts: Vec<(f64, f64)> = (0..log.len())
            .step_by(per_col)
            .map(|i| {
                let j = (i + per_col).min(log.len());
                let k = (i..j)
                    .max_by(|&a, &b| log.wake_late_us[a].total_cmp(&log.wake_late_us[b]))
                    .unwrap_or(i);
                (t(log.cycle[k]), (log.wake_late_us[k] as f64).max(0.1))
            })
            .collect();
        let mut chart = ChartBuilder::on(area)
            .caption(
                format!(
                    "{label}: {} cycles, {n_missed} deadlines missed (red)",
                    log.len()
                ),
                (FAMILY, 18),
            )
            .margin(10)
            .x_label_area_size(36)
            .y_label_area_size(70)
            .build_cartesian_2d(0f64..t_max, (0.1f64..y_max).log_scale())
            .map_err(plot_err)?;
        chart
            .configure_mesh()
            .x_desc("time since the first cycle [s]")
            .y_desc("wake-up lateness [µs]")
            .label_style((FAMILY, 13))
            .axis_desc_style((FAMILY, 14))
            .light_line_style(RGBColor(240, 240, 240))
            .draw()
            .map_err(plot_err)?;
        chart
            .draw_series(pts.iter().map(|&p| Circle::new(p, 1, COLOURS[2].filled())))
            .map_err(plot_err)?;
        chart
            .draw_series(
                misses
                    .iter()
                    .map(|&p| Cross::new(p, 5, MISS.stroke_width(2))),
            )
            .map_err(plot_err)?;
    }
    root.present().map_err(plot_err)?;
    Ok(())
}
