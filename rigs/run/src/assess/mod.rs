//! HIL verdicts beyond end-of-run numbers: signal assessments over time
//! (`[[expect.signal]]`), the timing-validity verdict of realtime runs
//! (`[test.timing]`, [`validity`]) and baselines with engineering
//! tolerances (`[expect.baseline]`, [`baseline`]).
//!
//! ```toml
//! [[expect.signal]]                      # bounds over a window
//! name = "damped"
//! always = "|vehicle_accel - final| < 0.1 m/s²"
//! from = "event + 0.5 s"
//! to = "end"
//!
//! [[expect.signal]]                      # trigger–response
//! when = "|clutch_slip_speed| > 1 rad/s"
//! then = "clutch_stuck == 1"
//! within = "1.5 s"
//! for = "0.5 s"
//!
//! [[expect.signal]]
//! never = "/engine/engine_speed > 6300 rpm"   # also: eventually = "..."
//! ```
//!
//! Everything is evaluated by one pure implementation ([`eval`]) over the
//! recorded signals ([`Recorded`]), for `rig test`, `rig run`, `rig replay`
//! and `rig inspect --assess`.

use std::fmt;

pub mod baseline;
pub mod eval;
pub mod expr;
pub mod recorded;
pub mod run;
pub mod units;
pub mod validity;

pub use eval::{evaluate, Outcome, Robustness, Verdict};
pub use expr::{Condition, SignalRef, TimeRef};
pub use recorded::{Recorded, Samples};

use crate::spec::{RunSpec, SpecError};
use expr::Anchor;

/// What an assessment requires.
#[derive(Debug, Clone, PartialEq)]
pub enum Rule {
    /// Bounds over the window: the condition holds at every sample.
    Always(Condition),
    Never(Condition),
    Eventually(Condition),
    /// Whenever `when` becomes true, `then` is true within `within_s` and
    /// stays true for `hold_s`.
    Response {
        when: Condition,
        then: Condition,
        within_s: f64,
        hold_s: f64,
    },
}

/// One `[[expect.signal]]` table, validated.
#[derive(Debug, Clone, PartialEq)]
pub struct Assessment {
    /// `name = "..."`, or empty.
    pub name: String,
    pub rule: Rule,
    pub from: TimeRef,
    pub to: TimeRef,
}

impl Assessment {
    /// The unit of the margin: the assessed signal's; seconds for a
    /// trigger–response (its bound is the delay).
    pub fn unit(&self) -> &'static str {
        match &self.rule {
            Rule::Always(c) | Rule::Never(c) | Rule::Eventually(c) => c.quantity.signal.unit,
            Rule::Response { .. } => "s",
        }
    }

    fn whole_run(&self) -> bool {
        self.from.anchor == Anchor::Start
            && self.from.offset_s == 0.0
            && self.to.anchor == Anchor::End
            && self.to.offset_s == 0.0
    }
}

impl fmt::Display for Assessment {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if !self.name.is_empty() {
            write!(f, "{}: ", self.name)?;
        }
        match &self.rule {
            Rule::Always(c) => write!(f, "always {}", c.text)?,
            Rule::Never(c) => write!(f, "never {}", c.text)?,
            Rule::Eventually(c) => write!(f, "eventually {}", c.text)?,
            Rule::Response {
                when,
                then,
                within_s,
                hold_s,
            } => {
                write!(
                    f,
                    "when {} then {} within {within_s} s",
                    when.text, then.text
                )?;
                if *hold_s > 0.0 {
                    write!(f, " for {hold_s} s")?;
                }
            }
        }
        if !self.whole_run() {
            write!(f, " from {} to {}", self.from, self.to)?;
        }
        Ok(())
    }
}

const KEYS: [&str; 10] = [
    "name",
    "always",
    "never",
    "eventually",
    "when",
    "then",
    "within",
    "for",
    "from",
    "to",
];

/// `[[expect.signal]]` of `file`: an array of tables.
pub fn parse_list(file: &str, v: &toml::Value) -> Result<Vec<Assessment>, SpecError> {
    let err = |key: String, reason: String| SpecError {
        file: file.to_string(),
        key,
        reason,
    };
    let tables: Vec<&toml::Table> = match v {
        toml::Value::Array(a) => a
            .iter()
            .map(|t| {
                t.as_table().ok_or_else(|| {
                    err(
                        "expect.signal".into(),
                        "expected [[expect.signal]] tables".into(),
                    )
                })
            })
            .collect::<Result<_, _>>()?,
        toml::Value::Table(t) => vec![t],
        other => {
            return Err(err(
                "expect.signal".into(),
                format!("expected [[expect.signal]] tables, got {other}"),
            ))
        }
    };
    tables
        .iter()
        .enumerate()
        .map(|(i, t)| parse_one(file, i, t))
        .collect()
}

fn parse_one(file: &str, i: usize, t: &toml::Table) -> Result<Assessment, SpecError> {
    let err = |key: &str, reason: String| SpecError {
        file: file.to_string(),
        key: format!("expect.signal[{i}].{key}"),
        reason,
    };
    if let Some(k) = t.keys().find(|k| !KEYS.contains(&k.as_str())) {
        return Err(err(k, format!("unknown key (known: {})", KEYS.join(", "))));
    }
    let text = |k: &str| -> Result<Option<&str>, SpecError> {
        match t.get(k) {
            None => Ok(None),
            Some(toml::Value::String(s)) => Ok(Some(s.as_str())),
            Some(other) => Err(err(
                k,
                format!(
                    "expected a string, got {other}{}",
                    if matches!(k, "within" | "for" | "from" | "to") {
                        " (times carry a unit: \"1.5 s\", \"300 ms\", \"event + 0.5 s\")"
                    } else {
                        ""
                    }
                ),
            )),
        }
    };
    let cond = |k: &str| -> Result<Option<Condition>, SpecError> {
        text(k)?
            .map(|s| Condition::parse(s).map_err(|e| err(k, e)))
            .transpose()
    };
    let kinds: Vec<&str> = ["always", "never", "eventually", "when"]
        .into_iter()
        .filter(|k| t.contains_key(*k))
        .collect();
    let rule = match kinds.as_slice() {
        ["always"] => Rule::Always(cond("always")?.unwrap_or_else(|| unreachable!())),
        ["never"] => Rule::Never(cond("never")?.unwrap_or_else(|| unreachable!())),
        ["eventually"] => Rule::Eventually(cond("eventually")?.unwrap_or_else(|| unreachable!())),
        ["when"] => {
            let when = cond("when")?.unwrap_or_else(|| unreachable!());
            let then = cond("then")?
                .ok_or_else(|| err("then", "missing: the response to \"when\"".into()))?;
            let dur = |k: &str| -> Result<Option<f64>, SpecError> {
                text(k)?
                    .map(|s| {
                        units::seconds(s).map_err(|e| err(k, e)).and_then(|d| {
                            if d >= 0.0 {
                                Ok(d)
                            } else {
                                Err(err(k, format!("\"{s}\": must be >= 0")))
                            }
                        })
                    })
                    .transpose()
            };
            Rule::Response {
                when,
                then,
                within_s: dur("within")?.ok_or_else(|| {
                    err(
                        "within",
                        "missing: how soon the response must follow, e.g. \"1.5 s\"".into(),
                    )
                })?,
                hold_s: dur("for")?.unwrap_or(0.0),
            }
        }
        [] => {
            return Err(err(
                "always",
                "missing: one of always, never, eventually or when (+ then)".into(),
            ))
        }
        many => {
            return Err(err(
                many[1],
                format!("give one of {} per [[expect.signal]]", many.join(", ")),
            ))
        }
    };
    if !matches!(rule, Rule::Response { .. }) {
        for k in ["then", "within", "for"] {
            if t.contains_key(k) {
                return Err(err(k, "only with when (trigger–response)".into()));
            }
        }
    }
    let time = |k: &str, default: &str| -> Result<TimeRef, SpecError> {
        TimeRef::parse(text(k)?.unwrap_or(default)).map_err(|e| err(k, e))
    };
    Ok(Assessment {
        name: text("name")?.unwrap_or("").to_string(),
        rule,
        from: time("from", "start")?,
        to: time("to", "end")?,
    })
}

/// The scenario's torque step [s] as written in its profile (the first
/// point before the demand leaves its initial value), if it has one.
pub fn nominal_event_s(spec: &RunSpec) -> Option<f64> {
    let pts = &spec.drive.engine_torque.0;
    let first = pts.first()?[1];
    let i = pts.iter().position(|p| p[1] != first)?;
    Some(pts[i.saturating_sub(1)][0])
}

/// Windows against the scenario: a window outside the run (or an event the
/// scenario has not) is bad input, before anything runs.
pub fn check_windows(file: &str, list: &[Assessment], spec: &RunSpec) -> Result<(), SpecError> {
    let duration = spec.drive.duration_s;
    let event = nominal_event_s(spec);
    for (i, a) in list.iter().enumerate() {
        let err = |key: &str, reason: String| SpecError {
            file: file.to_string(),
            key: format!("expect.signal[{i}].{key}"),
            reason,
        };
        // (earliest time, exact?) of each end of the window.
        let place = |key: &str, t: &TimeRef| -> Result<(f64, bool), SpecError> {
            let (base, exact) = match t.anchor {
                Anchor::Start => (0.0, true),
                Anchor::End => (duration, true),
                Anchor::Event => (
                    event.ok_or_else(|| {
                        err(
                            key,
                            "the scenario has no torque step: \"event\" is undefined".into(),
                        )
                    })?,
                    true,
                ),
                // Not before the torque step; where exactly, only the run says.
                Anchor::Activation | Anchor::Lockup => (event.unwrap_or(0.0), false),
            };
            let at = base + t.offset_s;
            if at > duration + 1e-9 || (exact && at < -1e-9) {
                return Err(err(
                    key,
                    format!(
                        "window outside the run: {t} is at {}{at:.3} s, the run is 0 .. {duration} s (drive.duration_s)",
                        if exact { "" } else { ">= " }
                    ),
                ));
            }
            Ok((at, exact))
        };
        let (from, fe) = place("from", &a.from)?;
        let (to, te) = place("to", &a.to)?;
        if fe && te && from >= to {
            return Err(err(
                "to",
                format!(
                    "empty window: from {} ({from:.3} s) is not before to {} ({to:.3} s)",
                    a.from, a.to
                ),
            ));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests;
