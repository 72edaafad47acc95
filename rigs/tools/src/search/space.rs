//! The search space of `rig search`: the knobs a candidate may perturb, how
//! far, and which value of each is "not perturbed" (what shrinking moves
//! towards). Declared in the scenario's `[search]` table:
//!
//! ```toml
//! [search]
//! seed = 1                                              # the search's own RNG (default 0)
//! budget = 200                                          # candidates (default; --budget overrides)
//! "links.controller_actuator.delay_ms" = "0..40"        # a float range
//! "links.sensors_controller.jitter_ms" = "0..5 step 0.5" # ... with its resolution
//! "links.sensors_controller.jitter_dist" = ["uniform", "normal", "exponential"]
//! "links.sensors_controller.seed" = "0..1000"           # seeds are whole numbers
//! "links.actuator_plant.stuck_from_s" = "6..10"         # shrinks towards the end (a shorter window)
//! "controller.gain" = "300..900"                        # any numeric key of the scenario
//! ```
//!
//! Without knobs the default space is the link faults the rig supports on
//! the three control links, within physical ranges ([`default_knobs`]).

use serde::{Deserialize, Serialize};

use rig_run::spec::SpecError;

/// What values a knob takes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "lowercase")]
pub enum Domain {
    /// `lo..=hi`, bisected down to `step`.
    Float { lo: f64, hi: f64, step: f64 },
    /// Whole numbers `lo..=hi` (seeds): no magnitude, only "other than nominal".
    Int { lo: i64, hi: i64 },
    /// One of the strings.
    Choice { values: Vec<String> },
}

/// One value of a knob.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum KnobValue {
    Float(f64),
    Int(i64),
    Text(String),
}

/// One perturbable `--set` key.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Knob {
    /// A `--set` key, e.g. `links.controller_actuator.delay_ms`.
    pub key: String,
    pub domain: Domain,
    /// The unperturbed value: what shrinking moves towards and what a knob
    /// left out of a candidate means (the scenario's own value is used then).
    /// For floats, the scenario's value if it lies in the range, else `lo`
    /// (`hi` for a `stuck_from_s`: the latest start is the shortest window).
    pub nominal: KnobValue,
}

impl Knob {
    /// The `--set` assignment of `v`.
    pub fn assignment(&self, v: &KnobValue) -> String {
        match v {
            // `{:?}` keeps the decimal point, so TOML reads a float.
            KnobValue::Float(x) => format!("{}={x:?}", self.key),
            KnobValue::Int(i) => format!("{}={i}", self.key),
            KnobValue::Text(s) => format!("{}=\"{s}\"", self.key),
        }
    }

    /// How far `v` is from nominal, in [0, 1] of the knob's range (floats);
    /// 0 for seeds (a seed is not a larger fault than another); 0.1 for a
    /// different choice.
    pub fn cost(&self, v: &KnobValue) -> f64 {
        match (&self.domain, v, &self.nominal) {
            (Domain::Float { lo, hi, .. }, KnobValue::Float(x), KnobValue::Float(n)) => {
                ((x - n).abs() / (hi - lo)).min(1.0)
            }
            (Domain::Choice { .. }, v, n) if v != n => 0.1,
            _ => 0.0,
        }
    }

    /// Whether `v` is the nominal value.
    pub fn is_nominal(&self, v: &KnobValue) -> bool {
        match (v, &self.nominal) {
            (KnobValue::Float(a), KnobValue::Float(b)) => (a - b).abs() < 1e-12,
            (a, b) => a == b,
        }
    }

    /// The value at `u` in [0, 1] of the knob's range: floats on their
    /// grid, whole numbers and choices in equal shares of the interval.
    /// Uniform `u` gives a uniform value; CMA-ES searches in `u`.
    pub fn from_unit(&self, u: f64) -> KnobValue {
        let u = if u.is_finite() {
            u.clamp(0.0, 1.0)
        } else {
            0.0
        };
        match &self.domain {
            Domain::Float { lo, hi, step } => {
                KnobValue::Float(quantise(lo + u * (hi - lo), *lo, *hi, *step))
            }
            Domain::Int { lo, hi } => {
                let span = (hi - lo + 1) as f64;
                KnobValue::Int((lo + (u * span).floor() as i64).min(*hi))
            }
            Domain::Choice { values } => {
                let i = ((u * values.len() as f64).floor() as usize).min(values.len() - 1);
                KnobValue::Text(values[i].clone())
            }
        }
    }

    /// The two ends of the knob (for checking the keys before anything runs).
    pub fn extremes(&self) -> [KnobValue; 2] {
        match &self.domain {
            Domain::Float { lo, hi, .. } => [KnobValue::Float(*lo), KnobValue::Float(*hi)],
            Domain::Int { lo, hi } => [KnobValue::Int(*lo), KnobValue::Int(*hi)],
            Domain::Choice { values } => [
                KnobValue::Text(values[0].clone()),
                KnobValue::Text(values[values.len() - 1].clone()),
            ],
        }
    }
}

/// The search space and settings of one scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Space {
    pub knobs: Vec<Knob>,
    pub seed: u64,
    pub budget: Option<usize>,
}

/// Parses `[search]` (or the default space when it declares no knob).
/// `scenario_value` gives the scenario's own value at a key, for nominals.
pub fn parse(
    file: &str,
    table: Option<&toml::Table>,
    scenario_value: &dyn Fn(&str) -> Option<toml::Value>,
) -> Result<Space, SpecError> {
    let err = |key: &str, reason: String| SpecError {
        file: file.to_string(),
        key: format!("search.{key}"),
        reason,
    };
    let empty = toml::Table::new();
    let t = table.unwrap_or(&empty);
    let mut space = Space {
        knobs: vec![],
        seed: 0,
        budget: None,
    };
    let mut with_default = false;
    for (key, v) in t {
        match key.as_str() {
            "seed" => {
                space.seed = v
                    .as_integer()
                    .filter(|s| *s >= 0)
                    .ok_or_else(|| err(key, format!("expected a whole number >= 0, got {v}")))?
                    as u64
            }
            "budget" => {
                space.budget = Some(
                    v.as_integer()
                        .filter(|b| *b >= 1)
                        .ok_or_else(|| err(key, format!("expected a whole number >= 1, got {v}")))?
                        as usize,
                )
            }
            "default_space" => {
                with_default = v
                    .as_bool()
                    .ok_or_else(|| err(key, format!("expected true or false, got {v}")))?
            }
            _ => {
                let domain = parse_domain(key, v).map_err(|r| err(key, r))?;
                space.knobs.push(knob(key, domain, scenario_value(key)));
            }
        }
    }
    if space.knobs.is_empty() || with_default {
        for k in default_knobs(scenario_value) {
            if !space.knobs.iter().any(|have| have.key == k.key) {
                space.knobs.push(k);
            }
        }
    }
    Ok(space)
}

fn parse_domain(key: &str, v: &toml::Value) -> Result<Domain, String> {
    if let Some(list) = v.as_array() {
        let values: Vec<String> = list
            .iter()
            .map(|x| x.as_str().map(String::from))
            .collect::<Option<_>>()
            .ok_or_else(|| format!("a choice is a list of strings, got {v}"))?;
        if values.is_empty() {
            return Err("an empty list of choices".into());
        }
        return Ok(Domain::Choice { values });
    }
    let text = v
        .as_str()
        .ok_or_else(|| format!("expected \"lo..hi\" (or a list of choices), got {v}"))?;
    let (range, step) = match text.split_once(" step ") {
        Some((r, s)) => (r, Some(s)),
        None => (text, None),
    };
    let (lo, hi) = range
        .split_once("..")
        .ok_or_else(|| format!("expected \"lo..hi\", got \"{text}\""))?;
    let num = |s: &str| -> Result<f64, String> {
        s.trim()
            .parse::<f64>()
            .ok()
            .filter(|x| x.is_finite())
            .ok_or_else(|| format!("\"{}\" in \"{text}\" is not a finite number", s.trim()))
    };
    let (lo, hi) = (num(lo)?, num(hi)?);
    if lo >= hi {
        return Err(format!("empty range \"{text}\" (need lo < hi)"));
    }
    if key.ends_with(".seed") {
        if lo.fract() != 0.0 || hi.fract() != 0.0 || lo < 0.0 {
            return Err(format!(
                "a seed range is whole numbers >= 0, got \"{text}\""
            ));
        }
        return Ok(Domain::Int {
            lo: lo as i64,
            hi: hi as i64,
        });
    }
    let step = match step {
        Some(s) => {
            let s = num(s)?;
            if s <= 0.0 || s > hi - lo {
                return Err(format!("step must be in (0, hi - lo], got {s}"));
            }
            s
        }
        None => (hi - lo) / 256.0,
    };
    Ok(Domain::Float { lo, hi, step })
}

fn knob(key: &str, domain: Domain, scenario: Option<toml::Value>) -> Knob {
    let nominal = match &domain {
        Domain::Float { lo, hi, .. } => {
            let own = scenario
                .as_ref()
                .and_then(|v| v.as_float().or(v.as_integer().map(|i| i as f64)))
                .filter(|x| (*lo..=*hi).contains(x));
            KnobValue::Float(own.unwrap_or(if key.ends_with("stuck_from_s") {
                *hi
            } else {
                *lo
            }))
        }
        Domain::Int { lo, hi } => KnobValue::Int(
            scenario
                .as_ref()
                .and_then(toml::Value::as_integer)
                .filter(|x| (*lo..=*hi).contains(x))
                .unwrap_or(*lo),
        ),
        Domain::Choice { values } => KnobValue::Text(
            scenario
                .as_ref()
                .and_then(|v| v.as_str().map(String::from))
                .filter(|s| values.contains(s))
                .unwrap_or_else(|| values[0].clone()),
        ),
    };
    Knob {
        key: key.to_string(),
        domain,
        nominal,
    }
}

/// The default space: every control link's delay, jitter, loss and noise,
/// within physical ranges, and its seed.
///
/// - delay 0–20 ms and jitter 0–5 ms (uniform): two ECU periods of
///   transport delay is far beyond a CAN/FlexRay ECU network, so a controller
///   failing only there is robust for practical purposes;
/// - loss 0–30 %;
/// - noise: wheel-speed sensor 0–0.05 rad/s (1σ; the ECU differentiates it
///   over 10 ms, so 0.05 rad/s is ≈ 1.5 m/s² of acceleration noise), clamp
///   force command and actual force 0–100 N (≈ 2 % of the nominal 4.6 kN).
pub fn default_knobs(scenario_value: &dyn Fn(&str) -> Option<toml::Value>) -> Vec<Knob> {
    let float = |lo: f64, hi: f64, step: f64| Domain::Float { lo, hi, step };
    let links = [
        ("sensors_controller", 0.05),
        ("controller_actuator", 100.0),
        ("actuator_plant", 100.0),
    ];
    let mut out = Vec::new();
    for (link, noise) in links {
        for (field, domain) in [
            ("delay_ms", float(0.0, 20.0, 0.5)),
            ("jitter_ms", float(0.0, 5.0, 0.25)),
            ("drop_prob", float(0.0, 0.3, 0.01)),
            ("noise_std", float(0.0, noise, noise / 50.0)),
            ("seed", Domain::Int { lo: 0, hi: 65535 }),
        ] {
            let key = format!("links.{link}.{field}");
            out.push(knob(&key, domain, scenario_value(&key)));
        }
    }
    out
}

/// `x` on the knob's grid (multiples of `step` from `lo`), inside the range.
pub fn quantise(x: f64, lo: f64, hi: f64, step: f64) -> f64 {
    (lo + ((x - lo) / step).round() * step).clamp(lo, hi)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn space(text: &str) -> Result<Space, SpecError> {
        let t: toml::Table = toml::from_str(text).unwrap();
        parse("s.toml", Some(&t), &|k: &str| {
            (k == "controller.gain").then_some(toml::Value::Float(600.0))
        })
    }

    #[test]
    fn declared_knobs_parse_with_their_nominals() {
        let s = space(
            r#"
            seed = 3
            budget = 50
            "links.controller_actuator.delay_ms" = "0..40 step 1"
            "links.sensors_controller.jitter_dist" = ["uniform", "normal"]
            "links.sensors_controller.seed" = "0..100"
            "links.actuator_plant.stuck_from_s" = "6..10"
            "controller.gain" = "300..900"
            "#,
        )
        .unwrap();
        assert_eq!((s.seed, s.budget), (3, Some(50)));
        assert_eq!(s.knobs.len(), 5);
        let by = |k: &str| s.knobs.iter().find(|x| x.key == k).unwrap();
        let delay = by("links.controller_actuator.delay_ms");
        assert_eq!(
            delay.domain,
            Domain::Float {
                lo: 0.0,
                hi: 40.0,
                step: 1.0
            }
        );
        assert_eq!(delay.nominal, KnobValue::Float(0.0));
        assert_eq!(delay.cost(&KnobValue::Float(10.0)), 0.25);
        assert_eq!(
            delay.assignment(&KnobValue::Float(10.0)),
            "links.controller_actuator.delay_ms=10.0"
        );
        assert_eq!(
            by("links.actuator_plant.stuck_from_s").nominal,
            KnobValue::Float(10.0)
        );
        assert_eq!(by("controller.gain").nominal, KnobValue::Float(600.0));
        assert_eq!(
            by("links.sensors_controller.seed").domain,
            Domain::Int { lo: 0, hi: 100 }
        );
        assert_eq!(
            by("links.sensors_controller.jitter_dist")
                .assignment(&KnobValue::Text("normal".into())),
            "links.sensors_controller.jitter_dist=\"normal\""
        );
    }

    #[test]
    fn no_knobs_means_the_default_link_space() {
        let s = space("seed = 1").unwrap();
        assert_eq!(s.knobs.len(), 15);
        assert!(s.knobs.iter().all(|k| k.key.starts_with("links.")));
        let with = space("default_space = true\n\"controller.gain\" = \"300..900\"").unwrap();
        assert_eq!(with.knobs.len(), 16);
    }

    #[test]
    fn bad_knobs_name_the_key_and_the_reason() {
        for (text, key, reason) in [
            (
                "\"controller.gain\" = \"900..300\"",
                "search.controller.gain",
                "empty range",
            ),
            (
                "\"controller.gain\" = 3",
                "search.controller.gain",
                "expected \"lo..hi\"",
            ),
            (
                "\"controller.gain\" = \"a..3\"",
                "search.controller.gain",
                "not a finite number",
            ),
            (
                "\"links.x.seed\" = \"0.5..3\"",
                "search.links.x.seed",
                "whole numbers",
            ),
            (
                "\"controller.gain\" = []",
                "search.controller.gain",
                "empty list",
            ),
            ("budget = 0", "search.budget", ">= 1"),
            (
                "\"controller.gain\" = \"0..1 step 2\"",
                "search.controller.gain",
                "step",
            ),
        ] {
            let e = space(text).unwrap_err();
            assert_eq!(e.key, key, "{text}");
            assert!(e.reason.contains(reason), "{text}: {}", e.reason);
        }
    }
}
