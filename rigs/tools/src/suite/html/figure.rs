//! The figure of a failing (INVALID, INCONCLUSIVE) test in the HTML report:
//! an inline SVG of what decided it.
//!
//! - A signal assessment: the bounded quantity over the run (from the run
//!   folder's trace.rrd, through [`rig_run::assess::eval::plotted`]), the
//!   bound as dashed red lines, the assessment's window shaded, the
//!   decision point (`at_s`: the worst sample, the deadline) marked.
//! - A number (a metric bound, a timing budget): a number line with the
//!   bound and the measured value.

use std::fmt::Write as _;
use std::path::Path;

use rig_run::assess::eval::Plotted;
use rig_run::assess::run::RunAssessment;
use rig_run::assess::{Outcome, Recorded, Verdict};

const W: f64 = 720.0;
const H: f64 = 260.0;
const LEFT: f64 = 64.0;
const RIGHT: f64 = 16.0;
const TOP: f64 = 28.0;
const BOTTOM: f64 = 36.0;
/// Points drawn at most (min and max per column keep the peaks).
const MAX_COLUMNS: usize = 700;

/// A failing signal assessment of the run in `dir`, drawn; `None` when the
/// run has none (or its files are not there), with the reason.
pub fn signal_figure(dir: &Path, scenario_file: &Path) -> Result<Option<String>, String> {
    let assess_path = dir.join(rig_run::assess::run::FILE);
    let Ok(text) = std::fs::read_to_string(&assess_path) else {
        return Ok(None);
    };
    let a: RunAssessment =
        serde_json::from_str(&text).map_err(|e| format!("{}: {e}", assess_path.display()))?;
    let Some(o) = a.signals.iter().find(|o| o.verdict != Verdict::Pass) else {
        return Ok(None);
    };
    let case =
        crate::suite::collect::load(scenario_file, 0, &[], false).map_err(|e| e.to_string())?;
    let Some(asked) = case
        .expect
        .signals
        .iter()
        .find(|s| s.to_string() == o.assessment)
    else {
        return Err(format!(
            "{}: no assessment \"{}\" any more",
            scenario_file.display(),
            o.assessment
        ));
    };
    let trace = viewer::rrd::read_trace(dir.join("trace.rrd")).map_err(|e| e.to_string())?;
    let duration = std::fs::read_to_string(dir.join(rig_run::spec::RUN_JSON))
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        .and_then(|v| v["drive"]["duration_s"].as_f64())
        .ok_or_else(|| {
            format!(
                "{}: no drive.duration_s",
                dir.join(rig_run::spec::RUN_JSON).display()
            )
        })?;
    let rec = Recorded::from_trace(&trace, duration);
    let p = rig_run::assess::eval::plotted(&rec, asked)?;
    Ok(Some(signal_svg(&p, o)))
}

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// "Nice" axis ticks over [lo, hi]: 1, 2 or 5 times a power of ten.
fn ticks(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    let span = (hi - lo).max(1e-12);
    let raw = span / n.max(1) as f64;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0]
        .iter()
        .map(|m| m * mag)
        .find(|s| *s >= raw)
        .unwrap_or(10.0 * mag);
    let first = (lo / step).ceil() as i64;
    let last = (hi / step).floor() as i64;
    (first..=last).map(|k| k as f64 * step).collect()
}

fn fmt_tick(v: f64) -> String {
    let s = format!("{v:.6}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" {
        "0".into()
    } else {
        s.into()
    }
}

/// The SVG of a signal assessment's quantity, bound, window and decision point.
pub fn signal_svg(p: &Plotted, o: &Outcome) -> String {
    let f = Frame::of(p, o);
    let mut s = String::new();
    let _ = write!(
        s,
        r#"<svg viewBox="0 0 {W} {H}" width="{W}" height="{H}" class="figure" role="img"><title>{}</title>"#,
        esc(&o.assessment)
    );
    let _ = write!(
        s,
        r##"<rect x="{LEFT}" y="{TOP}" width="{}" height="{}" fill="#fff" stroke="#bbb"/>"##,
        W - LEFT - RIGHT,
        H - TOP - BOTTOM
    );
    if let Some([a, b]) = o.window_s {
        f.window(&mut s, a, b);
    }
    f.axes(&mut s, p);
    f.signal(&mut s, p);
    for b in &p.bounds {
        f.bound(&mut s, *b);
    }
    if let Some(at) = o.at_s.filter(|t| t.is_finite()) {
        f.decision(&mut s, p, o, at);
    }
    s += "</svg>";
    s
}

/// What [`signal_svg`] shows: time [t0, t1] and value [lo, hi], mapped to
/// the plot area.
#[derive(Debug, Clone, Copy)]
struct Frame {
    t0: f64,
    t1: f64,
    lo: f64,
    hi: f64,
}

impl Frame {
    /// The window with a little of what led into it (a quarter of its
    /// length, at least 0.5 s), within the recording; the values shown
    /// there and the bounds, padded.
    fn of(p: &Plotted, o: &Outcome) -> Frame {
        let first = p.t_s.first().copied().unwrap_or(0.0);
        let last = p.t_s.last().copied().unwrap_or(1.0);
        let (t0, t1) = match o.window_s {
            Some([a, b]) if b > a => (
                (a - (0.25 * (b - a)).max(0.5)).max(first),
                b.min(last).max(a + 1e-9),
            ),
            _ => (first, last.max(first + 1e-9)),
        };
        let (mut lo, mut hi) = p
            .t_s
            .iter()
            .zip(&p.values)
            .filter(|(t, v)| **t >= t0 && **t <= t1 && v.is_finite())
            .map(|(_, v)| *v)
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
                (a.min(v), b.max(v))
            });
        for b in &p.bounds {
            lo = lo.min(*b);
            hi = hi.max(*b);
        }
        if !lo.is_finite() || !hi.is_finite() {
            (lo, hi) = (0.0, 1.0);
        }
        let pad = ((hi - lo) * 0.08).max(1e-9);
        Frame {
            t0,
            t1,
            lo: lo - pad,
            hi: hi + pad,
        }
    }

    /// The x of time `t` [s].
    fn x(&self, t: f64) -> f64 {
        LEFT + (t - self.t0) / (self.t1 - self.t0) * (W - LEFT - RIGHT)
    }

    /// The y of value `v`.
    fn y(&self, v: f64) -> f64 {
        TOP + (self.hi - v) / (self.hi - self.lo) * (H - TOP - BOTTOM)
    }

    /// The assessment's window [a, b] shaded (what of it is shown).
    fn window(&self, s: &mut String, a: f64, b: f64) {
        let (a, b) = (a.clamp(self.t0, self.t1), b.clamp(self.t0, self.t1));
        let _ = write!(
            s,
            r##"<rect class="window" x="{:.1}" y="{TOP}" width="{:.1}" height="{}" fill="#1f77b4" fill-opacity="0.08"/>"##,
            self.x(a),
            (self.x(b) - self.x(a)).max(0.5),
            H - TOP - BOTTOM
        );
    }

    /// Value grid and ticks, time ticks, the axis label and the title.
    fn axes(&self, s: &mut String, p: &Plotted) {
        for v in ticks(self.lo, self.hi, 5) {
            let _ = write!(
                s,
                r##"<line x1="{LEFT}" x2="{}" y1="{:.1}" y2="{:.1}" stroke="#eee"/><text x="{}" y="{:.1}" font-size="11" text-anchor="end" fill="#555">{}</text>"##,
                W - RIGHT,
                self.y(v),
                self.y(v),
                LEFT - 4.0,
                self.y(v) + 4.0,
                fmt_tick(v)
            );
        }
        for t in ticks(self.t0, self.t1, 8) {
            let _ = write!(
                s,
                r##"<text x="{:.1}" y="{}" font-size="11" text-anchor="middle" fill="#555">{}</text>"##,
                self.x(t),
                H - BOTTOM + 14.0,
                fmt_tick(t)
            );
        }
        let _ = write!(
            s,
            r##"<text x="{}" y="{}" font-size="11" text-anchor="middle" fill="#555">sim_time [s]</text>"##,
            (W + LEFT) / 2.0,
            H - 6.0
        );
        let _ = write!(
            s,
            r##"<text x="{LEFT}" y="16" font-size="12" fill="#222">{} [{}]</text>"##,
            esc(&p.label),
            esc(&p.unit)
        );
    }

    /// The quantity: min and max per pixel column, so no peak is lost.
    fn signal(&self, s: &mut String, p: &Plotted) {
        let (t0, t1) = (self.t0, self.t1);
        let cols = MAX_COLUMNS.min(p.t_s.len().max(1));
        let mut path = String::new();
        let mut col: Option<(usize, f64, f64)> = None;
        let flush = |path: &mut String, c: usize, mn: f64, mx: f64| {
            let cx = LEFT + (c as f64 + 0.5) / cols as f64 * (W - LEFT - RIGHT);
            let cmd = if path.is_empty() { 'M' } else { 'L' };
            let _ = write!(
                path,
                "{cmd}{cx:.1},{:.1}L{cx:.1},{:.1}",
                self.y(mn),
                self.y(mx)
            );
        };
        for (&t, &v) in p.t_s.iter().zip(&p.values) {
            if !v.is_finite() || t < t0 || t > t1 {
                continue;
            }
            let c = (((t - t0) / (t1 - t0)) * cols as f64)
                .floor()
                .clamp(0.0, cols as f64 - 1.0) as usize;
            col = match col {
                Some((k, mn, mx)) if k == c => Some((k, mn.min(v), mx.max(v))),
                Some((k, mn, mx)) => {
                    flush(&mut path, k, mn, mx);
                    Some((c, v, v))
                }
                None => Some((c, v, v)),
            };
        }
        if let Some((k, mn, mx)) = col {
            flush(&mut path, k, mn, mx);
        }
        let _ = write!(
            s,
            r##"<path class="signal" d="{path}" fill="none" stroke="#1f77b4" stroke-width="1.2"/>"##
        );
    }

    /// A bound `b` as a dashed red line, labelled.
    fn bound(&self, s: &mut String, b: f64) {
        let _ = write!(
            s,
            r##"<line class="bound" x1="{LEFT}" x2="{}" y1="{:.1}" y2="{:.1}" stroke="#d62728" stroke-width="1.5" stroke-dasharray="6 4"/><text x="{}" y="{:.1}" font-size="11" text-anchor="end" fill="#d62728">bound {}</text>"##,
            W - RIGHT,
            self.y(b),
            self.y(b),
            W - RIGHT - 4.0,
            self.y(b) - 4.0,
            fmt_tick(b)
        );
    }

    /// The decision point `at` [s]: a line, the value there circled, the
    /// time and the margin written beside it.
    fn decision(&self, s: &mut String, p: &Plotted, o: &Outcome, at: f64) {
        let xa = self.x(at.clamp(self.t0, self.t1));
        let v = p
            .t_s
            .partition_point(|&t| t <= at + 1e-12)
            .checked_sub(1)
            .map(|i| p.values[i]);
        let _ = write!(
            s,
            r##"<line class="decision" x1="{xa:.1}" x2="{xa:.1}" y1="{TOP}" y2="{}" stroke="#ff7f0e" stroke-width="1"/>"##,
            H - BOTTOM
        );
        if let Some(v) = v.filter(|v| v.is_finite()) {
            let _ = write!(
                s,
                r##"<circle cx="{xa:.1}" cy="{:.1}" r="4" fill="none" stroke="#ff7f0e" stroke-width="2"/>"##,
                self.y(v)
            );
        }
        let anchor = if xa > (W + LEFT) / 2.0 {
            "end"
        } else {
            "start"
        };
        let dx = if anchor == "end" { -4.0 } else { 4.0 };
        let margin = o
            .margin
            .map(|m| format!(", margin {} {}", fmt_tick(m), o.unit))
            .unwrap_or_default();
        let _ = write!(
            s,
            r##"<text x="{:.1}" y="{}" font-size="11" text-anchor="{anchor}" fill="#ff7f0e">decided at {at:.3} s{}</text>"##,
            xa + dx,
            TOP + 12.0,
            esc(&margin)
        );
    }
}

/// A number line: the bound and the measured value (a metric, a timing budget).
pub fn number_svg(what: &str, measured: f64, bound: f64, unit: &str) -> String {
    let (lo, hi) = (measured.min(bound).min(0.0), measured.max(bound));
    let pad = ((hi - lo) * 0.15).max(1e-9);
    let (lo, hi) = (lo - pad, hi + pad);
    let (w, h) = (W, 90.0);
    let x = |v: f64| LEFT + (v - lo) / (hi - lo) * (w - LEFT - RIGHT);
    let mut s = String::new();
    let _ = write!(
        s,
        r#"<svg viewBox="0 0 {w} {h}" width="{w}" height="{h}" class="figure" role="img"><title>{}</title>"#,
        esc(what)
    );
    let _ = write!(
        s,
        r##"<text x="{LEFT}" y="16" font-size="12" fill="#222">{}</text>"##,
        esc(what)
    );
    let _ = write!(
        s,
        r##"<line x1="{LEFT}" x2="{}" y1="50" y2="50" stroke="#888"/>"##,
        w - RIGHT
    );
    for t in ticks(lo, hi, 6) {
        let _ = write!(
            s,
            r##"<line x1="{0:.1}" x2="{0:.1}" y1="46" y2="54" stroke="#888"/><text x="{0:.1}" y="70" font-size="11" text-anchor="middle" fill="#555">{1}</text>"##,
            x(t),
            fmt_tick(t)
        );
    }
    let _ = write!(
        s,
        r##"<line class="bound" x1="{0:.1}" x2="{0:.1}" y1="30" y2="60" stroke="#d62728" stroke-width="2" stroke-dasharray="4 3"/><text x="{0:.1}" y="28" font-size="11" text-anchor="middle" fill="#d62728">bound {1} {2}</text>"##,
        x(bound),
        fmt_tick(bound),
        esc(unit)
    );
    let _ = write!(
        s,
        r##"<circle class="decision" cx="{0:.1}" cy="50" r="5" fill="#ff7f0e"/><text x="{0:.1}" y="86" font-size="11" text-anchor="middle" fill="#ff7f0e">measured {1} {2}</text>"##,
        x(measured),
        fmt_tick(measured),
        esc(unit)
    );
    s += "</svg>";
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_are_round_and_inside() {
        assert_eq!(ticks(0.0, 10.0, 5), vec![0.0, 2.0, 4.0, 6.0, 8.0, 10.0]);
        let t = ticks(-0.13, 0.41, 5);
        assert!(t.iter().all(|v| (-0.13..=0.41).contains(v)), "{t:?}");
        assert_eq!(fmt_tick(0.30000000000000004), "0.3");
    }

    #[test]
    fn a_signal_figure_draws_the_bound_the_window_and_the_decision() {
        let p = Plotted {
            label: "|vehicle_accel - final|".into(),
            unit: "m/s²".into(),
            t_s: (0..1000).map(|i| i as f64 * 0.01).collect(),
            values: (0..1000).map(|i| (i as f64 * 0.05).sin().abs()).collect(),
            bounds: vec![0.5],
        };
        let o = Outcome {
            assessment: "always |vehicle_accel - final| < 0.5 m/s² from event to end".into(),
            verdict: Verdict::Fail,
            margin: Some(-0.5),
            unit: "m/s²".into(),
            scale: Some(0.5),
            at_s: Some(6.0),
            window_s: Some([5.0, 10.0]),
            triggers: None,
            reason: "first violated at 5.1 s".into(),
        };
        let svg = signal_svg(&p, &o);
        for class in ["signal", "bound", "window", "decision"] {
            assert!(svg.contains(&format!("class=\"{class}\"")), "{class}");
        }
        assert!(svg.contains("decided at 6.000 s"));
        assert!(svg.contains("&lt; 0.5"), "the title is escaped");
    }
}
