//! Evaluating signal assessments on recorded signals: pure functions of a
//! [`Recorded`] and the parsed assessments, the same for every command.
//!
//! Semantics (signal temporal logic on sampled, zero-order-held signals):
//! - `always C` over [t₁, t₂]: every sample in force in the window satisfies C;
//!   margin = the smallest margin of C there (the worst sample).
//! - `never C`: no sample satisfies C; margin = −(largest margin of C).
//! - `eventually C`: some sample satisfies C; margin = the largest margin of C.
//! - `when W then R within D for H`: at every rising edge of W in the window
//!   (W true at the window's start counts), R becomes true at some s in
//!   [t, t + D] and stays true over [s, s + H]; margin = min over triggers of
//!   the best (max over s) of the smallest margin of R over [s, s + H].
//!
//! A verdict is only given when the recording decides it: a violation seen
//! is a FAIL even in a run cut short, but a window (or a response) the run
//! did not reach is INCONCLUSIVE, never a PASS.

use serde::{Deserialize, Serialize};

use super::expr::{Condition, Reference, TimeRef};
use super::recorded::{Recorded, Samples};
use super::{Assessment, Rule as Kind};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Verdict {
    Pass,
    Fail,
    Inconclusive,
}

impl Verdict {
    pub fn label(self) -> &'static str {
        match self {
            Verdict::Pass => "PASS",
            Verdict::Fail => "FAIL",
            Verdict::Inconclusive => "INCONCLUSIVE",
        }
    }
}

/// One assessment evaluated on one run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Outcome {
    /// The assessment as written, e.g. `always |vehicle_accel - final| < 0.1 m/s² from event + 0.5 s to end`.
    pub assessment: String,
    pub verdict: Verdict,
    /// Robustness margin in the signal's unit: ≥ 0 inside the bound, < 0
    /// outside (how far). `None` when nothing was evaluated (or no trigger).
    pub margin: Option<f64>,
    /// The unit of `margin` (the schema's unit of the assessed signal).
    pub unit: String,
    /// A natural size of the bound in `unit`, to normalise `margin` by
    /// ([`Outcome::robustness`]): the bound's |value| (half the width of a
    /// range), else the assessed quantity's peak |value| in the recording,
    /// else 1.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scale: Option<f64>,
    /// Where it was decided [s]: the worst sample, the first sample that
    /// satisfied an `eventually`, or the failed response's deadline.
    pub at_s: Option<f64>,
    /// The window as evaluated [s] (`None` when it could not be placed).
    pub window_s: Option<[f64; 2]>,
    /// Triggers seen (trigger–response only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub triggers: Option<usize>,
    /// Why it failed or is inconclusive, or a note.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub reason: String,
}

/// A check's signed robustness margin: `margin` > 0 passes by that much,
/// < 0 fails by that much, in the check's unit; `scale` is a natural size
/// of its bound in the same unit (> 0), so `margin / scale` compares checks
/// of different units (what a falsifying search minimises).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Robustness {
    pub margin: f64,
    pub scale: f64,
}

impl Robustness {
    /// `margin / scale`: dimensionless, same sign as the margin.
    pub fn normalised(&self) -> f64 {
        self.margin / self.scale
    }
}

impl Outcome {
    /// The signed margin and its scale; `None` when nothing was evaluated
    /// (no samples in the window, no trigger decided).
    pub fn robustness(&self) -> Option<Robustness> {
        let margin = self.margin?;
        Some(Robustness {
            margin,
            scale: self
                .scale
                .filter(|s| *s > 0.0 && s.is_finite())
                .unwrap_or(1.0),
        })
    }

    /// `margin -0.031 m/s² at 6.412 s`.
    pub fn describe(&self) -> String {
        let mut s = match self.margin {
            Some(m) => format!("margin {} {}", fmt_num(m), self.unit),
            None => "margin -".to_string(),
        };
        if let Some(t) = self.at_s {
            s += &format!(" at {t:.3} s");
        }
        if !self.reason.is_empty() {
            s += &format!(" ({})", self.reason);
        }
        s
    }
}

fn fmt_num(x: f64) -> String {
    let x = if x == 0.0 { 0.0 } else { x }; // no "-0"
    if x.is_infinite() {
        return if x > 0.0 {
            "+inf".into()
        } else {
            "-inf".into()
        };
    }
    let a = x.abs();
    if a != 0.0 && !(1e-3..1e6).contains(&a) {
        format!("{x:+.3e}")
    } else {
        format!("{x:+.4}")
    }
}

/// A condition evaluated per sample on its signal's grid.
struct CondSeries {
    t: Vec<f64>,
    margin: Vec<f64>,
    holds: Vec<bool>,
    /// How far the recording holds every signal it reads [s].
    reach: f64,
    /// The largest |quantity| in the recording (a fallback scale).
    peak: f64,
}

impl CondSeries {
    fn at(&self, t: f64) -> Option<usize> {
        self.t.partition_point(|&x| x <= t + 1e-12).checked_sub(1)
    }

    /// Indices of the samples in force during [from, to] (none when the
    /// recording ends before `from`: its last sample is not held beyond it).
    fn window(&self, from: f64, to: f64) -> std::ops::Range<usize> {
        if from >= self.reach {
            return 0..0;
        }
        let start = self
            .at(from)
            .unwrap_or_else(|| self.t.partition_point(|&x| x < from));
        let end = self.t.partition_point(|&x| x <= to + 1e-12);
        start..end.max(start)
    }
}

/// The quantity a condition bounds, over time: the samples' times [s], its
/// values (in the signal's unit) and how far the recording holds every
/// signal it reads [s].
fn quantity(rec: &Recorded, c: &Condition) -> Result<(Vec<f64>, Vec<f64>, f64), String> {
    let need = |s: &super::expr::SignalRef| -> Result<&Samples, String> {
        rec.get(s)
            .filter(|x| !x.t_s.is_empty())
            .ok_or_else(|| format!("no {s} in the recording"))
    };
    let q = &c.quantity;
    let main = need(&q.signal)?;
    let mut reach = main.reach_s();
    let mut x = main.v.clone();
    match q.minus {
        None => {}
        Some(Reference::Value(c)) => x.iter_mut().for_each(|v| *v -= c),
        Some(Reference::Final) => {
            if !rec.complete() {
                return Err(format!(
                    "the final value of {} is unknown: the run ended at {:.3} s of {} s",
                    q.signal,
                    rec.reach_s(),
                    rec.duration_s
                ));
            }
            let end = *main.t_s.last().unwrap_or(&0.0);
            let tail: Vec<f64> = main
                .t_s
                .iter()
                .zip(&main.v)
                .filter(|(t, _)| **t > end - 0.5)
                .map(|(_, v)| *v)
                .collect();
            let fin = tail.iter().sum::<f64>() / tail.len().max(1) as f64;
            x.iter_mut().for_each(|v| *v -= fin);
        }
        Some(Reference::Signal(r)) => {
            let other = need(&r)?;
            reach = reach.min(other.reach_s());
            for (v, t) in x.iter_mut().zip(&main.t_s) {
                *v -= other.at(*t).map_or(f64::NAN, |i| other.v[i]);
            }
        }
    }
    if q.abs {
        x.iter_mut().for_each(|v| *v = v.abs());
    }
    Ok((main.t_s.clone(), x, reach))
}

fn series(rec: &Recorded, c: &Condition) -> Result<CondSeries, String> {
    let (t, x, reach) = quantity(rec, c)?;
    Ok(CondSeries {
        peak: x
            .iter()
            .filter(|v| v.is_finite())
            .fold(0.0, |a: f64, v| a.max(v.abs())),
        t,
        margin: x.iter().map(|&v| c.op.margin(v)).collect(),
        holds: x.iter().map(|&v| c.op.holds(v)).collect(),
        reach,
    })
}

/// What a figure of an assessment draws: the quantity its bound is on
/// (for a trigger–response, the response's), over the whole recording.
#[derive(Debug, Clone, PartialEq)]
pub struct Plotted {
    /// The bounded quantity as written, e.g. `|vehicle_accel - final|`.
    pub label: String,
    pub unit: String,
    pub t_s: Vec<f64>,
    pub values: Vec<f64>,
    /// The bound's levels (one, or a range's two) in `unit`.
    pub bounds: Vec<f64>,
}

/// The series behind an assessment's verdict, for a figure of it.
pub fn plotted(rec: &Recorded, a: &Assessment) -> Result<Plotted, String> {
    let c = match &a.rule {
        Kind::Always(c) | Kind::Never(c) | Kind::Eventually(c) => c,
        Kind::Response { then, .. } => then,
    };
    let (t_s, values, _) = quantity(rec, c)?;
    let bounds = match c.op {
        super::expr::Op::In(lo, hi) => vec![lo, hi],
        super::expr::Op::Lt(v)
        | super::expr::Op::Le(v)
        | super::expr::Op::Gt(v)
        | super::expr::Op::Ge(v)
        | super::expr::Op::Eq(v)
        | super::expr::Op::Ne(v) => vec![v],
    };
    let text = c.text.trim();
    let label = text
        .find(['<', '>', '=', '!'])
        .map_or(text, |i| text[..i].trim())
        .split(" in ")
        .next()
        .unwrap_or(text)
        .to_string();
    Ok(Plotted {
        label,
        unit: c.quantity.signal.unit.to_string(),
        t_s,
        values,
        bounds,
    })
}

fn place(rec: &Recorded, t: &TimeRef) -> Result<f64, String> {
    rec.anchor(t.anchor)
        .map(|a| a + t.offset_s)
        .map_err(|why| format!("no {} in this run: {why}", t.anchor.name()))
}

/// Evaluates every assessment on `rec`.
pub fn evaluate(rec: &Recorded, assessments: &[Assessment]) -> Vec<Outcome> {
    assessments.iter().map(|a| evaluate_one(rec, a)).collect()
}

pub fn evaluate_one(rec: &Recorded, a: &Assessment) -> Outcome {
    let mut out = Outcome {
        assessment: a.to_string(),
        verdict: Verdict::Inconclusive,
        margin: None,
        unit: a.unit().to_string(),
        scale: None,
        at_s: None,
        window_s: None,
        triggers: None,
        reason: String::new(),
    };
    let window = place(rec, &a.from).and_then(|f| place(rec, &a.to).map(|t| (f, t)));
    let (from, to) = match window {
        Ok(w) => w,
        Err(why) => {
            out.reason = why;
            return out;
        }
    };
    out.window_s = Some([from, to]);
    if from > to {
        out.reason = format!("empty window: {from:.3} s .. {to:.3} s");
        return out;
    }
    let scale = |c: &Condition, s: &CondSeries| {
        Some(if c.op.scale() > 0.0 {
            c.op.scale()
        } else if s.peak > 0.0 {
            s.peak
        } else {
            1.0
        })
    };
    let result = match &a.rule {
        Kind::Always(c) | Kind::Never(c) | Kind::Eventually(c) => series(rec, c).map(|s| {
            out.scale = scale(c, &s);
            match &a.rule {
                Kind::Always(_) => always(&s, from, to, false, &mut out),
                Kind::Never(_) => always(&s, from, to, true, &mut out),
                _ => eventually(&s, from, to, &mut out),
            }
        }),
        Kind::Response {
            when,
            then,
            within_s,
            hold_s,
        } => series(rec, when).and_then(|w| {
            series(rec, then).map(|r| {
                out.scale = Some(if *within_s > 0.0 { *within_s } else { 1.0 });
                response(&w, &r, *within_s, *hold_s, from, to, &mut out)
            })
        }),
    };
    if let Err(why) = result {
        out.verdict = Verdict::Inconclusive;
        out.reason = why;
    }
    out
}

fn not_reached(s: &CondSeries, to: f64) -> String {
    format!(
        "the run ended at {:.3} s, before the window's end at {to:.3} s",
        s.reach.max(0.0)
    )
}

/// `always` (or `never`: the negation, margins flipped).
fn always(s: &CondSeries, from: f64, to: f64, negate: bool, out: &mut Outcome) {
    let idx = s.window(from, to);
    let ok = |i: usize| s.holds[i] != negate;
    let m = |i: usize| if negate { -s.margin[i] } else { s.margin[i] };
    let worst = idx.clone().min_by(|&a, &b| m(a).total_cmp(&m(b)));
    let first_bad = idx.clone().find(|&i| !ok(i));
    out.margin = worst.map(m);
    out.at_s = worst.map(|i| s.t[i]);
    out.verdict = if let Some(i) = first_bad {
        out.reason = format!("first violated at {:.3} s", s.t[i]);
        Verdict::Fail
    } else if s.reach < to - 1e-9 {
        out.reason = not_reached(s, to);
        Verdict::Inconclusive
    } else if worst.is_none() {
        out.reason = "no samples in the window".into();
        Verdict::Inconclusive
    } else {
        Verdict::Pass
    };
}

fn eventually(s: &CondSeries, from: f64, to: f64, out: &mut Outcome) {
    let idx = s.window(from, to);
    let best = idx
        .clone()
        .max_by(|&a, &b| s.margin[a].total_cmp(&s.margin[b]));
    if let Some(i) = idx.clone().find(|&i| s.holds[i]) {
        out.verdict = Verdict::Pass;
        out.margin = best.map(|b| s.margin[b]);
        out.at_s = Some(s.t[i]);
        return;
    }
    out.margin = best.map(|b| s.margin[b]);
    out.at_s = best.map(|b| s.t[b]);
    out.verdict = if s.reach < to - 1e-9 {
        out.reason = not_reached(s, to);
        Verdict::Inconclusive
    } else if best.is_none() {
        out.reason = "no samples in the window".into();
        Verdict::Inconclusive
    } else {
        out.reason = "never satisfied in the window".into();
        Verdict::Fail
    };
}

/// Per sample j of `r`: whether every sample holds over [t_j, t_j + hold]
/// (samples j ..= the one in force at t_j + hold).
fn hold_windows(r: &CondSeries, hold: f64) -> Vec<bool> {
    let n = r.t.len();
    let mut bad_prefix = vec![0usize; n + 1];
    for i in 0..n {
        bad_prefix[i + 1] = bad_prefix[i] + usize::from(!r.holds[i]);
    }
    let mut end = 0; // exclusive
    (0..n)
        .map(|j| {
            while end < n && r.t[end] <= r.t[j] + hold + 1e-12 {
                end += 1;
            }
            bad_prefix[end] - bad_prefix[j] == 0
        })
        .collect()
}

/// Trigger–response. The margin is in seconds, on the delay bound: for
/// each trigger, `within` minus the time the response took to start
/// holding (for `hold`); a response that came late, or not before the
/// recording ended, is negative by how late it was (at least). The
/// assessment's margin is the worst trigger's.
fn response(
    w: &CondSeries,
    r: &CondSeries,
    within: f64,
    hold: f64,
    from: f64,
    to: f64,
    out: &mut Outcome,
) {
    let idx = w.window(from, to);
    let triggers: Vec<f64> = idx
        .clone()
        .filter(|&i| w.holds[i] && (i == idx.start || !w.holds[i - 1]))
        .map(|i| w.t[i].max(from))
        .collect();
    out.triggers = Some(triggers.len());
    let ok = hold_windows(r, hold);
    let decided_by = |s: f64| s + hold <= r.reach + 1e-9;
    // Per decided trigger: (margin [s], time it was decided, failed?).
    let mut decided: Vec<(f64, f64, bool)> = Vec::new();
    let mut undecided = None;
    for &tk in &triggers {
        // The earliest time s >= tk from which the response holds for `hold`:
        // the sample in force at the trigger (from tk on), then each later one.
        let mut start = None;
        if let Some(j0) = r.at(tk).filter(|&j| r.t[j] < tk) {
            let last = r.at(tk + hold).unwrap_or(j0);
            if r.holds[j0..=last].iter().all(|&h| h) && decided_by(tk) {
                start = Some(tk);
            }
        }
        if start.is_none() {
            let first = r.t.partition_point(|&x| x < tk - 1e-12);
            start = (first..r.t.len())
                .take_while(|&j| decided_by(r.t[j]))
                .find(|&j| ok[j])
                .map(|j| r.t[j]);
        }
        match start {
            Some(s) => {
                let m = within - (s - tk);
                decided.push((m, if m >= 0.0 { s } else { tk + within }, m < 0.0));
            }
            // Not seen, and the recording reached past the deadline: late by
            // at least the time it had.
            None if decided_by(tk + within) => {
                let m = within - ((r.reach - hold) - tk);
                decided.push((m.min(0.0), tk + within, true));
            }
            None => {
                undecided.get_or_insert(tk);
            }
        }
    }
    let worst = decided.iter().copied().min_by(|a, b| a.0.total_cmp(&b.0));
    out.margin = worst.map(|w| w.0);
    out.at_s = worst.map(|w| w.1);
    let failed = decided.iter().filter(|d| d.2).count();
    if failed > 0 {
        let (_, at, _) = worst.unwrap_or_default();
        out.reason = format!(
            "{failed} of {} triggers without the response in time (worst: trigger at {:.3} s)",
            triggers.len(),
            at - within
        );
        out.verdict = Verdict::Fail;
    } else if let Some(tk) = undecided {
        out.reason = format!(
            "the run ended at {:.3} s, before the response to the trigger at {tk:.3} s was due",
            r.reach.min(w.reach)
        );
        out.verdict = Verdict::Inconclusive;
    } else if triggers.is_empty() && w.reach < to - 1e-9 {
        out.reason = not_reached(w, to);
        out.verdict = Verdict::Inconclusive;
    } else {
        if triggers.is_empty() {
            out.reason = "never triggered (vacuously true)".into();
        }
        out.verdict = Verdict::Pass;
    }
}
