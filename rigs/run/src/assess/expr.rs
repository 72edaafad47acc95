//! The small language of assessments: signal names from the schema,
//! conditions on them, and times relative to a run's events.
//!
//! ```text
//! signal     vehicle_accel | vehicle/vehicle_accel | /vehicle/vehicle_accel   (entity needed when a name is in two groups)
//! condition  LHS OP VALUE UNIT      OP: < <= > >= == !=
//!            LHS in LO..HI UNIT
//! LHS        SIGNAL | |SIGNAL| | SIGNAL - REF | |SIGNAL - REF|      REF: a signal (same unit), a value with its unit, or `final`
//! time       DURATION | ANCHOR | ANCHOR + DURATION | ANCHOR - DURATION
//!            ANCHOR: start, end, event (the torque step), activation (the ECU leaves idle), lockup (stuck for good)
//! ```

use std::fmt;

use hil_core::signals;

use super::units;

/// One signal of the schema.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SignalRef {
    /// Entity path, e.g. `/vehicle`.
    pub entity: &'static str,
    /// Bare name, e.g. `vehicle_accel`.
    pub name: &'static str,
    /// The schema's unit, e.g. `m/s²`.
    pub unit: &'static str,
}

impl fmt::Display for SignalRef {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}/{}", self.entity, self.name)
    }
}

/// Every assessable signal: the fixed groups of the schema (not the bus
/// bookkeeping, not the timing reports).
pub fn all_signals() -> Vec<SignalRef> {
    let mut out = Vec::new();
    for g in signals::fixed_groups() {
        for series in g.series_names() {
            let (name, unit) = series
                .split_once(" [")
                .map(|(n, u)| (n, u.trim_end_matches(']')))
                .unwrap_or((series, "-"));
            out.push(SignalRef {
                entity: g.entity(),
                name,
                unit,
            });
        }
    }
    out
}

/// A signal by name: bare when it is in one group only, else with its entity.
pub fn lookup(text: &str) -> Result<SignalRef, String> {
    let t = text.trim();
    let all = all_signals();
    let (entity, name) = match t.trim_start_matches('/').rsplit_once('/') {
        Some((e, n)) => (Some(format!("/{e}")), n),
        None => (None, t),
    };
    let found: Vec<SignalRef> = all
        .iter()
        .filter(|s| s.name == name && entity.as_deref().is_none_or(|e| e == s.entity))
        .copied()
        .collect();
    match found.as_slice() {
        [one] => Ok(*one),
        [] => {
            let near = all
                .iter()
                .filter(|s| s.name.contains(name) || name.contains(s.name))
                .map(|s| s.to_string())
                .take(4)
                .collect::<Vec<_>>();
            Err(format!(
                "unknown signal \"{t}\" (not in the signal schema, bus/core/src/signals.rs){}",
                if near.is_empty() {
                    String::new()
                } else {
                    format!("; did you mean {}?", near.join(" or "))
                }
            ))
        }
        many => Err(format!(
            "signal \"{t}\" is in {} groups: write {}",
            many.len(),
            many.iter()
                .map(|s| format!("\"{s}\""))
                .collect::<Vec<_>>()
                .join(" or ")
        )),
    }
}

/// What a signal is compared against.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Reference {
    /// Another signal, held (zero-order) at the first one's samples.
    Signal(SignalRef),
    /// The mean of the signal itself over the last 0.5 s of the run.
    Final,
    /// A constant, in the signal's unit (`|vehicle_accel - 1.5 m/s²|`).
    Value(f64),
}

/// The quantity a condition bounds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Quantity {
    pub signal: SignalRef,
    pub minus: Option<Reference>,
    pub abs: bool,
}

/// The comparison of a condition.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Op {
    Lt(f64),
    Le(f64),
    Gt(f64),
    Ge(f64),
    Eq(f64),
    Ne(f64),
    /// Inclusive.
    In(f64, f64),
}

/// `quantity op value`: true or false per sample, with a robustness margin
/// (how far inside (+) or outside (−) the bound the quantity is, in the
/// signal's unit).
#[derive(Debug, Clone, PartialEq)]
pub struct Condition {
    /// As written.
    pub text: String,
    pub quantity: Quantity,
    pub op: Op,
}

impl Op {
    pub fn holds(&self, x: f64) -> bool {
        match *self {
            Op::Lt(c) => x < c,
            Op::Le(c) => x <= c,
            Op::Gt(c) => x > c,
            Op::Ge(c) => x >= c,
            Op::Eq(c) => x == c,
            Op::Ne(c) => x != c,
            Op::In(lo, hi) => (lo..=hi).contains(&x),
        }
    }

    /// The bound's own size, a natural scale for its margin: |c|, or half
    /// the width of a range (0 for a bound at 0 or an empty range).
    pub fn scale(&self) -> f64 {
        match *self {
            Op::Lt(c) | Op::Le(c) | Op::Gt(c) | Op::Ge(c) | Op::Eq(c) | Op::Ne(c) => c.abs(),
            Op::In(lo, hi) => 0.5 * (hi - lo),
        }
    }

    /// Signed distance to the bound: ≥ 0 inside (> 0 for a strict bound
    /// that holds), < 0 outside. NaN is outside by infinity.
    pub fn margin(&self, x: f64) -> f64 {
        if x.is_nan() {
            return f64::NEG_INFINITY;
        }
        match *self {
            Op::Lt(c) | Op::Le(c) => c - x,
            Op::Gt(c) | Op::Ge(c) => x - c,
            Op::Eq(c) => -(x - c).abs(),
            Op::Ne(c) => (x - c).abs(),
            Op::In(lo, hi) => (x - lo).min(hi - x),
        }
    }
}

impl Condition {
    pub fn parse(text: &str) -> Result<Condition, String> {
        let t = text.trim();
        let (lhs, op, rhs) = split_op(t).ok_or_else(|| {
            format!("\"{t}\": expected SIGNAL OP VALUE UNIT (OP: < <= > >= == !=) or SIGNAL in LO..HI UNIT")
        })?;
        let quantity = parse_quantity(lhs)?;
        let unit = quantity.signal.unit;
        let value = |s: &str| units::value_in(s, unit).map_err(|e| format!("in \"{t}\": {e}"));
        let op = match op {
            "in" => {
                let (lo, hi) = rhs
                    .split_once("..")
                    .ok_or_else(|| format!("\"{t}\": expected LO..HI after in"))?;
                let hi_unit = units::split_number(hi).1;
                let lo = if units::split_number(lo).1.is_empty() && !hi_unit.is_empty() {
                    format!("{} {hi_unit}", lo.trim())
                } else {
                    lo.to_string()
                };
                let (lo, hi) = (value(&lo)?, value(hi)?);
                if lo > hi {
                    return Err(format!("\"{t}\": empty range"));
                }
                Op::In(lo, hi)
            }
            "<" => Op::Lt(value(rhs)?),
            "<=" => Op::Le(value(rhs)?),
            ">" => Op::Gt(value(rhs)?),
            ">=" => Op::Ge(value(rhs)?),
            "==" => Op::Eq(value(rhs)?),
            _ => Op::Ne(value(rhs)?),
        };
        Ok(Condition {
            text: t.to_string(),
            quantity,
            op,
        })
    }

    /// The signals it reads.
    pub fn signals(&self) -> Vec<SignalRef> {
        let mut v = vec![self.quantity.signal];
        if let Some(Reference::Signal(s)) = self.quantity.minus {
            v.push(s);
        }
        v
    }
}

fn split_op(t: &str) -> Option<(&str, &'static str, &str)> {
    if let Some((l, r)) = t.split_once(" in ") {
        return Some((l.trim(), "in", r.trim()));
    }
    for op in ["<=", ">=", "==", "!=", "<", ">"] {
        if let Some(i) = t.find(op) {
            return Some((t[..i].trim(), op, t[i + op.len()..].trim()));
        }
    }
    None
}

fn parse_quantity(lhs: &str) -> Result<Quantity, String> {
    let (inner, abs) = match lhs.strip_prefix('|').and_then(|s| s.strip_suffix('|')) {
        Some(inner) => (inner.trim(), true),
        None if lhs.contains('|') => {
            return Err(format!("\"{lhs}\": absolute value bars must enclose the whole left side, e.g. |clutch_slip_speed|"))
        }
        None => (lhs, false),
    };
    let (sig, minus) = match inner.split_once('-') {
        Some((s, r)) => (s.trim(), Some(r.trim())),
        None => (inner, None),
    };
    let signal = lookup(sig)?;
    let minus = match minus {
        None => None,
        Some("final") => Some(Reference::Final),
        Some(r)
            if r.starts_with(|c: char| c.is_ascii_digit() || c == '.' || c == '-' || c == '+') =>
        {
            Some(Reference::Value(
                units::value_in(r, signal.unit).map_err(|e| format!("in \"{lhs}\": {e}"))?,
            ))
        }
        Some(r) => {
            let other = lookup(r)?;
            if other.unit != signal.unit {
                return Err(format!(
                    "\"{lhs}\": {signal} is in {} but {other} is in {}",
                    signal.unit, other.unit
                ));
            }
            Some(Reference::Signal(other))
        }
    };
    Ok(Quantity { signal, minus, abs })
}

/// A named instant of a run, found in its recorded signals.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Anchor {
    Start,
    End,
    /// The scenario's torque step (`metrics.event_time_s`).
    Event,
    /// The ECU leaves idle (`/controller/mode` ≥ 1).
    Activation,
    /// The clutch is stuck for good after the event (`event_time_s + lockup_time_s`).
    Lockup,
}

impl Anchor {
    pub const ALL: [Anchor; 5] = [
        Anchor::Start,
        Anchor::End,
        Anchor::Event,
        Anchor::Activation,
        Anchor::Lockup,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Anchor::Start => "start",
            Anchor::End => "end",
            Anchor::Event => "event",
            Anchor::Activation => "activation",
            Anchor::Lockup => "lockup",
        }
    }
}

/// A time: an anchor plus an offset [s].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TimeRef {
    pub anchor: Anchor,
    pub offset_s: f64,
}

impl fmt::Display for TimeRef {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match (self.anchor, self.offset_s) {
            (Anchor::Start, o) => write!(f, "{o} s"),
            (a, 0.0) => write!(f, "{}", a.name()),
            (a, o) if o < 0.0 => write!(f, "{} - {} s", a.name(), -o),
            (a, o) => write!(f, "{} + {o} s", a.name()),
        }
    }
}

impl TimeRef {
    pub fn parse(text: &str) -> Result<TimeRef, String> {
        let t = text.trim();
        for a in Anchor::ALL {
            if let Some(rest) = t.strip_prefix(a.name()) {
                let rest = rest.trim();
                if rest.is_empty() {
                    return Ok(TimeRef {
                        anchor: a,
                        offset_s: 0.0,
                    });
                }
                let (sign, d) = match (rest.strip_prefix('+'), rest.strip_prefix('-')) {
                    (Some(d), _) => (1.0, d),
                    (_, Some(d)) => (-1.0, d),
                    _ => {
                        return Err(format!(
                            "\"{t}\": expected {} + DURATION or - DURATION",
                            a.name()
                        ))
                    }
                };
                let d = units::seconds(d)?;
                if d < 0.0 {
                    return Err(format!("\"{t}\": write the sign once"));
                }
                return Ok(TimeRef {
                    anchor: a,
                    offset_s: sign * d,
                });
            }
        }
        if t.starts_with(|c: char| c.is_ascii_digit() || c == '.' || c == '-' || c == '+') {
            return Ok(TimeRef {
                anchor: Anchor::Start,
                offset_s: units::seconds(t)?,
            });
        }
        Err(format!(
            "\"{t}\": expected a time such as \"6.3 s\" or \"event + 300 ms\" (anchors: {})",
            Anchor::ALL.map(Anchor::name).join(", ")
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn signals_resolve_by_name_or_entity() {
        let a = lookup("vehicle_accel").unwrap();
        assert_eq!((a.entity, a.unit), ("/vehicle", "m/s²"));
        assert_eq!(lookup("/actuator/clamp_force").unwrap().entity, "/actuator");
        assert_eq!(lookup("clutch/clamp_force").unwrap().entity, "/clutch");
        let e = lookup("clamp_force").unwrap_err();
        assert!(e.contains("/clutch/clamp_force") && e.contains("/actuator/clamp_force"));
        let e = lookup("vehicle_acel").unwrap_err();
        assert!(e.contains("unknown signal"), "{e}");
    }

    #[test]
    fn conditions_parse_with_units_and_margins() {
        let c = Condition::parse("|vehicle_accel - final| < 0.1 m/s²").unwrap();
        assert!(c.quantity.abs && c.quantity.minus == Some(Reference::Final));
        assert_eq!(c.op, Op::Lt(0.1));
        assert!((c.op.margin(0.04) - 0.06).abs() < 1e-12);
        let c = Condition::parse("/actuator/clamp_force in 0..4 kN").unwrap();
        assert_eq!(c.op, Op::In(0.0, 4000.0));
        assert_eq!(c.op.margin(3900.0), 100.0);
        assert_eq!(c.op.margin(-5.0), -5.0);
        let c = Condition::parse("clutch_stuck == 1").unwrap();
        assert!(c.op.holds(1.0) && !c.op.holds(0.0));
        assert!(Condition::parse("engine_speed > 6300").is_err());
        let e = Condition::parse("/engine/engine_speed > 6300").unwrap_err();
        assert!(e.contains("no unit") && e.contains("rad/s"), "{e}");
        assert!(Condition::parse("/engine/engine_speed > 6300 rpm").is_ok());
        assert!(Condition::parse("vehicle_accel - clutch_slip_speed > 0 m/s²").is_err());
        assert!(Condition::parse("vehicle_accel about 3").is_err());
    }

    #[test]
    fn times_are_absolute_or_relative_to_events() {
        assert_eq!(
            TimeRef::parse("event + 300 ms").unwrap(),
            TimeRef {
                anchor: Anchor::Event,
                offset_s: 0.3
            }
        );
        assert_eq!(TimeRef::parse("lockup").unwrap().anchor, Anchor::Lockup);
        assert_eq!(TimeRef::parse("6.5 s").unwrap().offset_s, 6.5);
        assert_eq!(TimeRef::parse("end - 1 s").unwrap().offset_s, -1.0);
        assert!(TimeRef::parse("6.5").is_err());
        assert!(TimeRef::parse("tip-in + 1 s").is_err());
    }
}
