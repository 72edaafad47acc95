//! Baselines with engineering tolerances (Simulink Test's baseline
//! criteria): per signal an absolute and a relative value tolerance and a
//! leading and a lagging time tolerance.
//!
//! The band at a run sample t is formed by the baseline shifted over
//! [−lead, +lag] and widened by the value tolerance:
//! `upper(t) = max { b(τ) + tol(τ) : τ ∈ [t − lag, t + lead] }`,
//! `lower(t) = min { b(τ) − tol(τ) : … }`, `tol(τ) = max(abs, rel·|b(τ)|)`,
//! over the baseline samples in force in that interval (zero-order hold). A
//! run that lags the baseline by d ≤ lag (or leads by d ≤ lead) lies in
//! the band; the margin is `min(upper − x, x − lower)` (≥ 0 inside), in
//! the signal's unit.
//!
//! ```toml
//! [expect.baseline]
//! path = "golden/tip-in-lockstep.rrd"    # relative to the scenario file
//! lead = "2 ms"                          # defaults for every signal
//! lag = "2 ms"
//! signals.vehicle_accel = { abs = "0.05 m/s²", rel = 0.05 }
//! signals."/actuator/clamp_force" = { abs = "50 N", lag = "5 ms" }
//! ```

use std::collections::VecDeque;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::expr::{lookup, SignalRef};
use super::recorded::Samples;
use super::units;
use crate::spec::SpecError;

/// Tolerances of one compared signal.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tolerance {
    pub signal: SignalRef,
    /// In the signal's unit.
    pub abs: f64,
    pub rel: f64,
    pub lead_s: f64,
    pub lag_s: f64,
}

/// `[expect.baseline]`, validated.
#[derive(Debug, Clone, PartialEq)]
pub struct Baseline {
    /// As written (relative to the scenario file's folder).
    pub shown: String,
    pub path: PathBuf,
    pub signals: Vec<Tolerance>,
}

/// Tolerance defaults given on the baseline table itself.
#[derive(Default, Clone, Copy)]
struct Defaults {
    rel: f64,
    lead_s: f64,
    lag_s: f64,
}

impl Baseline {
    pub fn parse(
        file: &str,
        dir: &Path,
        v: &toml::Value,
        require: bool,
    ) -> Result<Baseline, SpecError> {
        let err = |key: &str, reason: String| baseline_err(file, key, reason);
        let t = v.as_table().ok_or_else(|| {
            err(
                "",
                "expected a table: { path, lead, lag, signals.<name> = { abs, rel, lead, lag } }"
                    .into(),
            )
        })?;
        for k in t.keys() {
            if !matches!(k.as_str(), "path" | "lead" | "lag" | "rel" | "signals") {
                return Err(err(
                    &format!(".{k}"),
                    "unknown key (known: path, lead, lag, rel, signals)".into(),
                ));
            }
        }
        let (shown, path) = recording_path(file, dir, t, require)?;
        let defaults = Defaults {
            rel: rel(file, t, "")?.unwrap_or(0.0),
            lead_s: duration(file, t, "lead", "")?.unwrap_or(0.0),
            lag_s: duration(file, t, "lag", "")?.unwrap_or(0.0),
        };
        let list = t
            .get("signals")
            .and_then(|s| s.as_table())
            .filter(|s| !s.is_empty())
            .ok_or_else(|| {
                err(
                    ".signals",
                    "missing: the compared signals, e.g. signals.vehicle_accel = { abs = \"0.05 m/s²\" }"
                        .into(),
                )
            })?;
        let mut signals = Vec::new();
        for (name, spec) in list {
            signals.push(signal_tolerance(file, name, spec, defaults)?);
        }
        Ok(Baseline {
            shown,
            path,
            signals,
        })
    }
}

/// A problem with `expect.baseline<key>` of `file`.
fn baseline_err(file: &str, key: &str, reason: String) -> SpecError {
    SpecError {
        file: file.to_string(),
        key: format!("expect.baseline{key}"),
        reason,
    }
}

/// `path`: as written, and joined to the scenario's folder `dir`; with
/// `require`, the recording must exist.
fn recording_path(
    file: &str,
    dir: &Path,
    t: &toml::Table,
    require: bool,
) -> Result<(String, PathBuf), SpecError> {
    let err = |key: &str, reason: String| baseline_err(file, key, reason);
    let shown = t
        .get("path")
        .and_then(|p| p.as_str())
        .ok_or_else(|| err(".path", "missing: the baseline recording (.rrd)".into()))?
        .to_string();
    let path = dir.join(&shown);
    if require && !path.is_file() {
        return Err(err(
            ".path",
            format!(
                "{}: no such file (rig test --update-golden writes it)",
                path.display()
            ),
        ));
    }
    Ok((shown, path))
}

/// The time tolerance `k` (`lead`, `lag`) of table `t` at `prefix`, if given.
fn duration(file: &str, t: &toml::Table, k: &str, prefix: &str) -> Result<Option<f64>, SpecError> {
    let err = |key: &str, reason: String| baseline_err(file, key, reason);
    match t.get(k) {
        None => Ok(None),
        Some(toml::Value::String(s)) => {
            let d = units::seconds(s).map_err(|e| err(&format!("{prefix}.{k}"), e))?;
            if d < 0.0 {
                return Err(err(
                    &format!("{prefix}.{k}"),
                    format!("\"{s}\": must be >= 0"),
                ));
            }
            Ok(Some(d))
        }
        Some(other) => Err(err(
            &format!("{prefix}.{k}"),
            format!("expected a duration such as \"2 ms\", got {other}"),
        )),
    }
}

/// The relative tolerance of table `t` at `prefix`, if given.
fn rel(file: &str, t: &toml::Table, prefix: &str) -> Result<Option<f64>, SpecError> {
    let err = |key: &str, reason: String| baseline_err(file, key, reason);
    match t.get("rel") {
        None => Ok(None),
        Some(x) => {
            let r = x
                .as_float()
                .or_else(|| x.as_integer().map(|i| i as f64))
                .filter(|r| r.is_finite() && *r >= 0.0)
                .ok_or_else(|| {
                    err(
                        &format!("{prefix}.rel"),
                        format!("expected a fraction >= 0 (0.05 = 5 %), got {x}"),
                    )
                })?;
            Ok(Some(r))
        }
    }
}

/// `signals.<name> = { abs, rel, lead, lag }`: the signal and its
/// tolerances, the table's `defaults` where not given.
fn signal_tolerance(
    file: &str,
    name: &str,
    spec: &toml::Value,
    defaults: Defaults,
) -> Result<Tolerance, SpecError> {
    let err = |key: &str, reason: String| baseline_err(file, key, reason);
    let prefix = format!(".signals.{name}");
    let signal = lookup(name).map_err(|e| err(&prefix, e))?;
    let st = spec.as_table().ok_or_else(|| {
        err(
            &prefix,
            format!("expected {{ abs = \"… {}\", rel, lead, lag }}", signal.unit),
        )
    })?;
    if let Some(k) = st
        .keys()
        .find(|k| !matches!(k.as_str(), "abs" | "rel" | "lead" | "lag"))
    {
        return Err(err(
            &format!("{prefix}.{k}"),
            "unknown key (known: abs, rel, lead, lag)".into(),
        ));
    }
    Ok(Tolerance {
        signal,
        abs: abs_tolerance(file, st, &prefix, signal)?,
        rel: rel(file, st, &prefix)?.unwrap_or(defaults.rel),
        lead_s: duration(file, st, "lead", &prefix)?.unwrap_or(defaults.lead_s),
        lag_s: duration(file, st, "lag", &prefix)?.unwrap_or(defaults.lag_s),
    })
}

/// The absolute tolerance of `signal` (0 if not given) in its unit: a
/// quantity with a unit, or a bare number for a dimensionless signal.
fn abs_tolerance(
    file: &str,
    st: &toml::Table,
    prefix: &str,
    signal: SignalRef,
) -> Result<f64, SpecError> {
    let err = |key: &str, reason: String| baseline_err(file, key, reason);
    let abs = match st.get("abs") {
        None => 0.0,
        Some(toml::Value::String(s)) => {
            units::value_in(s, signal.unit).map_err(|e| err(&format!("{prefix}.abs"), e))?
        }
        Some(other) if !units::has_dimension(signal.unit) => other
            .as_float()
            .or_else(|| other.as_integer().map(|i| i as f64))
            .ok_or_else(|| {
                err(
                    &format!("{prefix}.abs"),
                    format!("expected a number, got {other}"),
                )
            })?,
        Some(other) => {
            return Err(err(
                &format!("{prefix}.abs"),
                format!(
                    "{other} has no unit; {signal} is in {}: write e.g. abs = \"{other} {}\"",
                    signal.unit, signal.unit
                ),
            ))
        }
    };
    if !(abs.is_finite() && abs >= 0.0) {
        return Err(err(&format!("{prefix}.abs"), "must be >= 0".into()));
    }
    Ok(abs)
}

/// One signal of a run against its baseline.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SignalComparison {
    /// `entity/name`.
    pub signal: String,
    pub unit: String,
    pub abs: f64,
    pub rel: f64,
    pub lead_s: f64,
    pub lag_s: f64,
    /// Run samples compared (with baseline samples in their interval).
    pub compared: usize,
    /// Run samples outside the baseline's time span.
    pub not_compared: usize,
    /// Run samples outside the band.
    pub violations: usize,
    /// Smallest margin over the compared samples (≥ 0: inside the band).
    pub margin: Option<f64>,
    /// A natural size of the tolerance in the signal's unit, to normalise
    /// `margin` by: max(abs, rel · peak |baseline|), else the peak
    /// |baseline|, else 1.
    #[serde(default)]
    pub scale: f64,
    /// Where the smallest margin is [s].
    pub worst_s: Option<f64>,
    pub first_violation_s: Option<f64>,
    /// Run and baseline value at the first violation.
    pub first_violation: Option<[f64; 2]>,
    pub pass: bool,
    /// The band at the run's samples (`NaN` where not compared); not
    /// serialised, for the overlay recording.
    #[serde(skip)]
    pub band: Band,
}

/// The tolerance band at a run's sample times.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Band {
    pub t_s: Vec<f64>,
    pub lower: Vec<f64>,
    pub upper: Vec<f64>,
}

/// Slack of the time comparisons [s].
const EPS_S: f64 = 1e-12;

/// Compares `run` with `baseline` under `tol` (both in the signal's unit).
pub fn compare(run: &Samples, baseline: &Samples, tol: &Tolerance) -> SignalComparison {
    let b = baseline;
    let mut out = nothing_compared_yet(run, b, tol);
    let (first_b, last_b) = match (b.t_s.first(), b.t_s.last()) {
        (Some(&f), Some(&l)) => (f, l),
        _ => {
            out.not_compared = run.t_s.len();
            out.band.lower = vec![f64::NAN; run.t_s.len()];
            out.band.upper = vec![f64::NAN; run.t_s.len()];
            return out;
        }
    };
    let mut window = BandWindow::new(b, tol);
    for (&t, &x) in run.t_s.iter().zip(&run.v) {
        let (from, to) = (t - tol.lag_s, t + tol.lead_s);
        if to < first_b - EPS_S || from > last_b + b.interval_s() + EPS_S {
            out.not_compared_at_sample();
            continue;
        }
        match window.bounds(from, to) {
            Some((upper, lower)) => out.compared_at_sample(t, x, upper, lower, b),
            None => out.not_compared_at_sample(),
        }
    }
    out.pass = out.violations == 0 && out.compared > 0;
    out
}

/// The comparison of `run` against `b` before any sample: the tolerances,
/// the scale, room for the band.
fn nothing_compared_yet(run: &Samples, b: &Samples, tol: &Tolerance) -> SignalComparison {
    SignalComparison {
        signal: tol.signal.to_string(),
        unit: tol.signal.unit.to_string(),
        abs: tol.abs,
        rel: tol.rel,
        lead_s: tol.lead_s,
        lag_s: tol.lag_s,
        compared: 0,
        not_compared: 0,
        violations: 0,
        margin: None,
        scale: tolerance_scale(b, tol),
        worst_s: None,
        first_violation_s: None,
        first_violation: None,
        pass: false,
        band: Band {
            t_s: run.t_s.clone(),
            lower: Vec::with_capacity(run.t_s.len()),
            upper: Vec::with_capacity(run.t_s.len()),
        },
    }
}

/// [`SignalComparison::scale`]: max(abs, rel · peak |baseline|), else the
/// peak |baseline|, else 1.
fn tolerance_scale(b: &Samples, tol: &Tolerance) -> f64 {
    let peak =
        b.v.iter()
            .filter(|v| v.is_finite())
            .fold(0.0, |a: f64, v| a.max(v.abs()));
    let tol = tol.abs.max(tol.rel * peak);
    if tol > 0.0 {
        tol
    } else if peak > 0.0 {
        peak
    } else {
        1.0
    }
}

/// The band's bounds over the baseline samples in force in a window that
/// only moves forward: sliding maximum and minimum (monotonic queues of
/// indices, each sample entering and leaving once).
struct BandWindow<'a> {
    t_s: &'a [f64],
    /// Baseline plus / minus its value tolerance, per sample.
    hi: Vec<f64>,
    lo: Vec<f64>,
    max_q: VecDeque<usize>,
    min_q: VecDeque<usize>,
    /// Exclusive: baseline samples with τ <= t + lead.
    end: usize,
}

impl<'a> BandWindow<'a> {
    fn new(b: &'a Samples, tol: &Tolerance) -> Self {
        let width = |v: f64| tol.abs.max(tol.rel * v.abs());
        BandWindow {
            t_s: &b.t_s,
            hi: b.v.iter().map(|&v| v + width(v)).collect(),
            lo: b.v.iter().map(|&v| v - width(v)).collect(),
            max_q: VecDeque::new(),
            min_q: VecDeque::new(),
            end: 0,
        }
    }

    /// (upper, lower) over the samples in force in [from, to]; `None` if
    /// there is none.
    fn bounds(&mut self, from: f64, to: f64) -> Option<(f64, f64)> {
        let (hi, lo) = (&self.hi, &self.lo);
        while self.end < self.t_s.len() && self.t_s[self.end] <= to + EPS_S {
            let end = self.end;
            while self.max_q.back().is_some_and(|&k| hi[k] <= hi[end]) {
                self.max_q.pop_back();
            }
            self.max_q.push_back(end);
            while self.min_q.back().is_some_and(|&k| lo[k] >= lo[end]) {
                self.min_q.pop_back();
            }
            self.min_q.push_back(end);
            self.end += 1;
        }
        // The first sample in force in the interval: the newest at or before `from`.
        let start = self
            .t_s
            .partition_point(|&x| x <= from + EPS_S)
            .saturating_sub(1);
        while self.max_q.front().is_some_and(|&k| k < start) {
            self.max_q.pop_front();
        }
        while self.min_q.front().is_some_and(|&k| k < start) {
            self.min_q.pop_front();
        }
        let (Some(&kh), Some(&kl)) = (self.max_q.front(), self.min_q.front()) else {
            return None;
        };
        Some((hi[kh], lo[kl]))
    }
}

impl SignalComparison {
    /// A run sample with no baseline to compare it with.
    fn not_compared_at_sample(&mut self) {
        self.not_compared += 1;
        self.band.lower.push(f64::NAN);
        self.band.upper.push(f64::NAN);
    }

    /// Run sample `x` at `t` against the band [lower, upper]: its margin,
    /// the worst one so far, the first violation (with baseline `b`'s value).
    fn compared_at_sample(&mut self, t: f64, x: f64, upper: f64, lower: f64, b: &Samples) {
        self.band.lower.push(lower);
        self.band.upper.push(upper);
        self.compared += 1;
        let margin = if x.is_nan() {
            f64::NEG_INFINITY
        } else {
            (upper - x).min(x - lower)
        };
        if self.margin.is_none_or(|m| margin < m) {
            self.margin = Some(margin);
            self.worst_s = Some(t);
        }
        if margin < 0.0 {
            self.violations += 1;
            if self.first_violation_s.is_none() {
                self.first_violation_s = Some(t);
                let bi = b.at(t).unwrap_or(0);
                self.first_violation = Some([x, b.v[bi]]);
            }
        }
    }
}

impl SignalComparison {
    /// The signed margin (> 0 inside the band) and its scale.
    pub fn robustness(&self) -> Option<super::Robustness> {
        Some(super::Robustness {
            margin: self.margin?,
            scale: if self.scale > 0.0 { self.scale } else { 1.0 },
        })
    }

    /// One line: `vehicle/vehicle_accel: margin +0.012 m/s² at 6.41 s (lead 2 ms, lag 2 ms, abs 0.05)`.
    pub fn describe(&self) -> String {
        let mut s = format!(
            "{}: {} (abs {} {}, rel {}, lead {} ms, lag {} ms)",
            self.signal,
            match (self.margin, self.worst_s) {
                (Some(m), Some(t)) => format!("margin {m:+.4} {} at {t:.3} s", self.unit),
                _ => "nothing compared".into(),
            },
            self.abs,
            self.unit,
            self.rel,
            self.lead_s * 1e3,
            self.lag_s * 1e3,
        );
        if let (Some(t), Some([x, b])) = (self.first_violation_s, self.first_violation) {
            s += &format!(
                "; {} samples outside the band, first at {t:.3} s (run {x:.4}, baseline {b:.4})",
                self.violations
            );
        }
        if self.not_compared > 0 {
            s += &format!(
                "; {} run samples outside the baseline's span",
                self.not_compared
            );
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 5 Hz sine of amplitude 1 sampled at 1 kHz for 2 s, delayed by
    /// `shift` ticks (negative: ahead), held at the ends.
    fn sine(shift: i64) -> Samples {
        let n = 2000i64;
        let b = |k: i64| (2.0 * std::f64::consts::PI * 5.0 * k.clamp(0, n - 1) as f64 * 1e-3).sin();
        Samples {
            t_s: (0..n).map(|k| k as f64 * 1e-3).collect(),
            v: (0..n).map(|k| b(k - shift)).collect(),
        }
    }

    fn tol(lead_ms: f64, lag_ms: f64) -> Tolerance {
        Tolerance {
            signal: lookup("vehicle_accel").unwrap(),
            abs: 1e-9,
            rel: 0.0,
            lead_s: lead_ms * 1e-3,
            lag_s: lag_ms * 1e-3,
        }
    }

    #[test]
    fn lead_and_lag_tolerate_a_shift_up_to_their_size() {
        let base = sine(0);
        // A copy one tick late (lag) or early (lead): inside a 2 ms tolerance.
        for shift in [1, 2, -1, -2] {
            let c = compare(&sine(shift), &base, &tol(2.0, 2.0));
            assert!(c.pass, "shift {shift}: {}", c.describe());
            assert!(c.margin.unwrap() >= 0.0 && c.compared == 2000);
        }
        // Three ticks is more than the tolerance: rejected, with the first
        // violation and a margin of the size of the excess (slope 2π·5/s
        // times ~1 ms at the zero crossings).
        let c = compare(&sine(3), &base, &tol(2.0, 2.0));
        assert!(!c.pass && c.violations > 0, "{}", c.describe());
        let m = c.margin.unwrap();
        let slope = 2.0 * std::f64::consts::PI * 5.0;
        assert!(m < 0.0 && m > -1.5e-3 * slope, "{m}");
        assert!(c.first_violation_s.unwrap() < 0.1, "{}", c.describe());
        // Lead and lag are separate: a late copy needs lag, not lead.
        assert!(!compare(&sine(1), &base, &tol(2.0, 0.0)).pass);
        assert!(compare(&sine(-1), &base, &tol(2.0, 0.0)).pass);
        // Without a time tolerance a one-tick shift is a value difference.
        assert!(!compare(&sine(1), &base, &tol(0.0, 0.0)).pass);
        let mut value = tol(0.0, 0.0);
        value.abs = 0.04;
        assert!(compare(&sine(1), &base, &value).pass);
    }

    #[test]
    fn the_baseline_table_parses_with_units_and_defaults() {
        let v: toml::Value = toml::from_str(
            "path = \"golden/x.rrd\"\nlead = \"2 ms\"\nlag = \"3 ms\"\n\
             signals.vehicle_accel = { abs = \"0.05 m/s²\", rel = 0.05 }\n\
             signals.\"/actuator/clamp_force\" = { abs = \"0.1 kN\", lag = \"5 ms\" }\n",
        )
        .unwrap();
        let b = Baseline::parse("t.toml", Path::new("d"), &v, false).unwrap();
        assert_eq!(b.path, Path::new("d/golden/x.rrd"));
        let f = b
            .signals
            .iter()
            .find(|t| t.signal.entity == "/actuator")
            .unwrap();
        assert!((f.abs - 100.0).abs() < 1e-9 && (f.lag_s - 5e-3).abs() < 1e-12);
        assert!((f.lead_s - 2e-3).abs() < 1e-12);
        let a = b
            .signals
            .iter()
            .find(|t| t.signal.name == "vehicle_accel")
            .unwrap();
        assert_eq!((a.abs, a.rel), (0.05, 0.05));
        let bad = |text: &str| {
            let v: toml::Value = toml::from_str(text).unwrap();
            Baseline::parse("t.toml", Path::new("."), &v, false)
                .unwrap_err()
                .to_string()
        };
        let e = bad("path = \"x.rrd\"\nsignals.vehicle_accel = { abs = 0.05 }");
        assert!(
            e.contains("expect.baseline.signals.vehicle_accel.abs") && e.contains("no unit"),
            "{e}"
        );
        let e = bad("path = \"x.rrd\"\nsignals.vehicle_acel = { abs = \"1 m/s²\" }");
        assert!(e.contains("unknown signal"), "{e}");
        let e = bad("path = \"x.rrd\"\nlag = 2\nsignals.vehicle_accel = {}");
        assert!(e.contains("expect.baseline.lag"), "{e}");
        let v: toml::Value =
            toml::from_str("path = \"nope.rrd\"\nsignals.vehicle_accel = {}").unwrap();
        let e = Baseline::parse("t.toml", Path::new("."), &v, true)
            .unwrap_err()
            .to_string();
        assert!(e.contains("no such file"), "{e}");
    }
}
