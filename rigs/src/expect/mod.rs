//! `[expect]` and `[test]` in scenario files: parsed and validated before
//! anything runs, then checked against a finished run's `summary.json`.
//!
//! ```toml
//! [test]
//! mode = "lockstep"                        # realtime (default) | lockstep | inprocess
//! kill = "controller@6.05"                 # optional fault injection, as `rig run --kill`
//!
//! [expect]
//! outcome = "completed"                    # the default
//! faults = ["killed", "failsafe"]          # kinds that must occur; any other kind fails (default: none)
//! warnings = []                            # or allow_warnings = ["limit-cycle"] (default: not checked)
//! accel_p2p_first_mps2 = "< 0.2"           # a bare name is a metric: metrics.accel_p2p_first_mps2
//! "timing.plant.deadline_misses" = "<= 10" # any number in summary.json by dotted path
//! golden = { path = "golden/tip-in.rrd", rel_tol = 1e-9, abs_tol = 1e-9 }
//! ```
//!
//! Bounds: `< x`, `<= x`, `> x`, `>= x`, `== x`, `!= x`, `a..b` (inclusive),
//! `x +- tol` (or `x ± tol`), or a bare number (equality).

use std::collections::BTreeSet;
use std::fmt;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use serde_json::Value;

pub mod assessed;
pub mod schema;

use crate::assess::baseline::Baseline;
use crate::assess::validity::TimingBudget;
use crate::assess::Assessment;
use crate::spec::{Mode, RunSpec, SpecError};
use crate::summary::{FaultKind, Outcome};
use schema::{summary_shape, Shape};

/// The `[expect]` and `[test]` tables of a scenario file (parsed from its
/// TOML), validated. [`resolve`] calls it for every scenario file, so
/// `rig run` rejects a malformed `[expect]` as well.
pub fn parse_tables(
    file: &str,
    expect: Option<&toml::Table>,
    test: Option<&toml::Table>,
    require_golden: bool,
) -> Result<Option<(Expectations, TestOptions)>, SpecError> {
    let dir = Path::new(file).parent().unwrap_or(Path::new("."));
    let options = TestOptions::parse(file, test)?;
    match expect {
        Some(t) => Ok(Some((
            Expectations::parse(file, dir, t, require_golden)?,
            options,
        ))),
        None if test.is_some() => Err(SpecError {
            file: file.into(),
            key: "test".into(),
            reason: "a [test] table needs an [expect] table".into(),
        }),
        None => Ok(None),
    }
}

/// Resolves a scenario like [`RunSpec::resolve`] and validates its
/// `[expect]` and `[test]` tables too: what every command that runs a
/// scenario uses, so a malformed test table is bad input before anything runs.
pub fn resolve(
    scenario: &str,
    controller: Option<&str>,
    sets: &[String],
) -> Result<RunSpec, SpecError> {
    resolve_tables(scenario, controller, sets).map(|(spec, _)| spec)
}

/// [`resolve`], also returning the validated `[expect]` and `[test]` tables.
pub fn resolve_tables(
    scenario: &str,
    controller: Option<&str>,
    sets: &[String],
) -> Result<(RunSpec, Option<(Expectations, TestOptions)>), SpecError> {
    let (spec, tables) = RunSpec::resolve_with_tables(scenario, controller, sets)?;
    let parsed = parse_tables(
        &tables.file,
        tables.expect.as_ref(),
        tables.test.as_ref(),
        false,
    )?;
    if let Some((e, _)) = &parsed {
        // Windows against the scenario as resolved (its duration, its torque step).
        crate::assess::check_windows(&tables.file, &e.signals, &spec)?;
    }
    Ok((spec, parsed))
}

/// A numeric bound.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "op", rename_all = "snake_case")]
pub enum Bound {
    Lt {
        value: f64,
    },
    Le {
        value: f64,
    },
    Gt {
        value: f64,
    },
    Ge {
        value: f64,
    },
    Eq {
        value: f64,
    },
    Ne {
        value: f64,
    },
    /// Inclusive.
    Range {
        low: f64,
        high: f64,
    },
    Approx {
        value: f64,
        tol: f64,
    },
}

impl Bound {
    pub fn parse(text: &str) -> Result<Bound, String> {
        let t = text.trim();
        let num = |s: &str| -> Result<f64, String> {
            let s = s.trim();
            let v: f64 = s
                .parse()
                .map_err(|_| format!("malformed bound \"{text}\": \"{s}\" is not a number"))?;
            if v.is_finite() {
                Ok(v)
            } else {
                Err(format!("malformed bound \"{text}\": must be finite"))
            }
        };
        for (op, make) in [
            ("<=", (|v| Bound::Le { value: v }) as fn(f64) -> Bound),
            (">=", |v| Bound::Ge { value: v }),
            ("==", |v| Bound::Eq { value: v }),
            ("!=", |v| Bound::Ne { value: v }),
            ("<", |v| Bound::Lt { value: v }),
            (">", |v| Bound::Gt { value: v }),
        ] {
            if let Some(rest) = t.strip_prefix(op) {
                return num(rest).map(make);
            }
        }
        for sep in ["+-", "±"] {
            if let Some((v, tol)) = t.split_once(sep) {
                let (value, tol) = (num(v)?, num(tol)?);
                if tol < 0.0 {
                    return Err(format!("bound \"{text}\": the tolerance must be >= 0"));
                }
                return Ok(Bound::Approx { value, tol });
            }
        }
        if let Some((lo, hi)) = t.strip_prefix("in ").unwrap_or(t).split_once("..") {
            let (low, high) = (num(lo)?, num(hi)?);
            if low > high {
                return Err(format!("bound \"{text}\": empty range"));
            }
            return Ok(Bound::Range { low, high });
        }
        match t.parse::<f64>() {
            Ok(v) if v.is_finite() => Ok(Bound::Eq { value: v }),
            _ => Err(format!("malformed bound \"{text}\" (expected < x, <= x, > x, >= x, == x, != x, a..b or x +- tol)")),
        }
    }

    pub fn holds(&self, x: f64) -> bool {
        match *self {
            Bound::Lt { value } => x < value,
            Bound::Le { value } => x <= value,
            Bound::Gt { value } => x > value,
            Bound::Ge { value } => x >= value,
            Bound::Eq { value } => x == value,
            Bound::Ne { value } => x != value,
            Bound::Range { low, high } => (low..=high).contains(&x),
            Bound::Approx { value, tol } => (x - value).abs() <= tol,
        }
    }

    /// Robustness of `x` against this bound, in the figure's unit: how far
    /// inside (> 0) or outside (< 0) of it `x` lies. A strict bound met with
    /// equality and an equality missed are negative; `==` met is 0 and `!=`
    /// met is the distance. The sign says what [`Bound::holds`] says except
    /// at a strict bound's edge (0 there, and failing).
    pub fn margin(&self, x: f64) -> f64 {
        match *self {
            Bound::Lt { value } | Bound::Le { value } => value - x,
            Bound::Gt { value } | Bound::Ge { value } => x - value,
            Bound::Eq { value } => -(x - value).abs(),
            Bound::Ne { value } => (x - value).abs(),
            Bound::Range { low, high } => (x - low).min(high - x),
            Bound::Approx { value, tol } => tol - (x - value).abs(),
        }
    }

    /// The scale margins of this bound are compared at (so a margin of 0.1
    /// m/s² and one of 3 deadline misses can be ranked): the bound's own
    /// size, or 1 for a bound at 0.
    pub fn scale(&self) -> f64 {
        let s = match *self {
            Bound::Lt { value }
            | Bound::Le { value }
            | Bound::Gt { value }
            | Bound::Ge { value }
            | Bound::Eq { value }
            | Bound::Ne { value } => value.abs(),
            Bound::Range { low, high } => 0.5 * (high - low),
            Bound::Approx { value, tol } => tol.max(value.abs() * 1e-3),
        };
        if s > 0.0 && s.is_finite() {
            s
        } else {
            1.0
        }
    }
}

impl fmt::Display for Bound {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Bound::Lt { value } => write!(f, "< {value}"),
            Bound::Le { value } => write!(f, "<= {value}"),
            Bound::Gt { value } => write!(f, "> {value}"),
            Bound::Ge { value } => write!(f, ">= {value}"),
            Bound::Eq { value } => write!(f, "== {value}"),
            Bound::Ne { value } => write!(f, "!= {value}"),
            Bound::Range { low, high } => write!(f, "in {low}..{high}"),
            Bound::Approx { value, tol } => write!(f, "{value} +- {tol}"),
        }
    }
}

/// One bound on one figure of summary.json.
#[derive(Debug, Clone, PartialEq)]
pub struct FigureBound {
    /// The key as written in the file.
    pub key: String,
    /// The dotted path into summary.json.
    pub path: String,
    pub bound: Bound,
}

/// Which warnings a run may have.
#[derive(Debug, Clone, PartialEq)]
pub enum WarningRule {
    NotChecked,
    /// `warnings = [...]`: exactly these kinds (as a set).
    Exactly(Vec<String>),
    /// `allow_warnings = [...]`: any of these kinds, nothing else.
    Allow(Vec<String>),
}

#[derive(Debug, Clone, PartialEq)]
pub struct Golden {
    /// As written (relative to the scenario file's folder).
    pub shown: String,
    pub path: PathBuf,
    pub rel_tol: f64,
    pub abs_tol: f64,
}

/// The `[expect]` table of one scenario file.
#[derive(Debug, Clone, PartialEq)]
pub struct Expectations {
    pub outcome: Outcome,
    /// Fault kinds that must occur.
    pub faults: Vec<FaultKind>,
    /// Fault kinds that may occur.
    pub allow_faults: Vec<FaultKind>,
    pub warnings: WarningRule,
    pub bounds: Vec<FigureBound>,
    pub golden: Option<Golden>,
    /// `[[expect.signal]]`: assessments over time ([`crate::assess`]).
    pub signals: Vec<Assessment>,
    /// `[expect.baseline]`: a recording with engineering tolerances.
    pub baseline: Option<Baseline>,
}

/// The `[test]` table: how `rig test` runs the scenario.
#[derive(Debug, Clone, PartialEq, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TestOptions {
    /// realtime (default), lockstep or inprocess.
    #[serde(default)]
    pub mode: Option<String>,
    /// PROCESS@T_S, as `rig run --kill`.
    #[serde(default)]
    pub kill: Option<String>,
    #[serde(default)]
    pub restart_after: Option<f64>,
    /// continue (default) or halt.
    #[serde(default)]
    pub on_death: Option<String>,
    /// `[test.timing]`: the timing a realtime run must keep to be valid
    /// (absent: the defaults from the rates, [`crate::assess::validity`]).
    #[serde(default)]
    pub timing: Option<TimingBudget>,
}

impl TestOptions {
    pub fn parse(file: &str, table: Option<&toml::Table>) -> Result<TestOptions, SpecError> {
        let err = |key: &str, reason: String| SpecError {
            file: file.to_string(),
            key: format!("test.{key}"),
            reason,
        };
        let Some(table) = table else {
            return Ok(TestOptions::default());
        };
        let o: TestOptions = plant_rt::params::deserialize_named(toml::Value::Table(table.clone()))
            .map_err(|e| err(&e.key, e.reason))?;
        if let Some(m) = &o.mode {
            m.parse::<Mode>().map_err(|e| err("mode", e))?;
        }
        if let Some(k) = &o.kill {
            let ok = k.split_once('@').is_some_and(|(who, at)| {
                [
                    "plant",
                    "actuator",
                    "controller",
                    "viewer",
                    "plant-rt",
                    "actuator-model",
                    "controller-rt",
                ]
                .contains(&who)
                    && at.parse::<f64>().is_ok_and(|t| t.is_finite() && t >= 0.0)
            });
            if !ok {
                return Err(err("kill", format!("expected PROCESS@T_S (plant, actuator, controller or viewer; T_S >= 0), got \"{k}\"")));
            }
            if o.mode.as_deref() == Some("inprocess") {
                return Err(err(
                    "kill",
                    "needs mode realtime or lockstep (inprocess runs no processes)".into(),
                ));
            }
        }
        if let Some(r) = o.restart_after {
            if o.kill.is_none() {
                return Err(err("restart_after", "needs test.kill".into()));
            }
            if !(r.is_finite() && r >= 0.0) {
                return Err(err(
                    "restart_after",
                    format!("must be a finite number of seconds >= 0, got {r}"),
                ));
            }
        }
        if let Some(b) = &o.timing {
            b.validate(file)?;
        }
        if let Some(d) = &o.on_death {
            if !matches!(d.as_str(), "continue" | "halt") {
                return Err(err(
                    "on_death",
                    format!("expected continue or halt, got \"{d}\""),
                ));
            }
        }
        Ok(o)
    }

    /// The scenario's own mode (realtime if it names none).
    pub fn mode(&self) -> Mode {
        self.mode
            .as_deref()
            .and_then(parse_mode)
            .unwrap_or(Mode::Realtime)
    }

    /// Whether the test can run in `mode` (fault injection needs processes).
    pub fn runs_in(&self, mode: Mode) -> Result<(), String> {
        if self.kill.is_some() && mode == Mode::Inprocess {
            return Err("--kill needs realtime or lockstep (inprocess runs no processes)".into());
        }
        Ok(())
    }
}

/// A mode name (`[test] mode`, `summary.json` `mode`) by [`Mode`]'s one parser.
pub fn parse_mode(s: &str) -> Option<Mode> {
    s.parse().ok()
}

impl Expectations {
    /// Parse and validate `[expect]` of `file`; `dir` is the scenario file's
    /// folder (golden paths are relative to it).
    /// With `require_golden` a golden recording that does not exist is an
    /// error (`rig test`); without, only its syntax is checked (`rig run`,
    /// `rig test --update-golden`, which writes it).
    pub fn parse(
        file: &str,
        dir: &Path,
        table: &toml::Table,
        require_golden: bool,
    ) -> Result<Expectations, SpecError> {
        let err = |key: &str, reason: String| SpecError {
            file: file.to_string(),
            key: format!("expect.{key}"),
            reason,
        };
        let strings = |key: &str, v: &toml::Value| -> Result<Vec<String>, SpecError> {
            let arr = v
                .as_array()
                .ok_or_else(|| err(key, format!("expected an array of strings, got {v}")))?;
            arr.iter()
                .map(|s| {
                    s.as_str().map(String::from).ok_or_else(|| {
                        err(key, format!("expected an array of strings, got {s} in it"))
                    })
                })
                .collect()
        };
        let mut e = Expectations {
            outcome: Outcome::Completed,
            faults: vec![],
            allow_faults: vec![],
            warnings: WarningRule::NotChecked,
            bounds: vec![],
            golden: None,
            signals: vec![],
            baseline: None,
        };
        if table.contains_key("warnings") && table.contains_key("allow_warnings") {
            return Err(err(
                "allow_warnings",
                "give either warnings (exactly these) or allow_warnings (at most these), not both"
                    .into(),
            ));
        }
        for (key, v) in table {
            match key.as_str() {
                "outcome" => {
                    let o = v
                        .as_str()
                        .ok_or_else(|| err(key, format!("expected a string, got {v}")))?;
                    e.outcome = Outcome::parse(o).ok_or_else(|| {
                        err(
                            key,
                            format!(
                                "expected one of {}, got \"{o}\"",
                                Outcome::ALL.map(Outcome::name).join(", ")
                            ),
                        )
                    })?;
                }
                "faults" | "allow_faults" => {
                    let kinds = strings(key, v)?
                        .iter()
                        .map(|k| {
                            FaultKind::parse(k).ok_or_else(|| {
                                err(
                                    key,
                                    format!(
                                        "unknown fault kind \"{k}\" (known: {})",
                                        FaultKind::ALL.map(FaultKind::name).join(", ")
                                    ),
                                )
                            })
                        })
                        .collect::<Result<Vec<_>, _>>()?;
                    if key == "faults" {
                        e.faults = kinds;
                    } else {
                        e.allow_faults = kinds;
                    }
                }
                "warnings" | "allow_warnings" => {
                    let kinds = strings(key, v)?;
                    if let Some(k) = kinds
                        .iter()
                        .find(|k| !crate::metrics::warning::ALL.contains(&k.as_str()))
                    {
                        return Err(err(
                            key,
                            format!(
                                "unknown warning kind \"{k}\" (known: {})",
                                crate::metrics::warning::ALL.join(", ")
                            ),
                        ));
                    }
                    e.warnings = if key == "warnings" {
                        WarningRule::Exactly(kinds)
                    } else {
                        WarningRule::Allow(kinds)
                    };
                }
                "golden" => e.golden = Some(parse_golden(file, dir, v, require_golden)?),
                "signal" => e.signals = crate::assess::parse_list(file, v)?,
                "baseline" => e.baseline = Some(Baseline::parse(file, dir, v, require_golden)?),
                _ => collect_bounds(file, key, v, &mut e.bounds)?,
            }
        }
        Ok(e)
    }

    /// Check a finished run. `summary` is its summary.json.
    pub fn check(&self, summary: &Value) -> Vec<Check> {
        let mut out = Vec::new();
        let outcome = summary
            .get("outcome")
            .and_then(Value::as_str)
            .unwrap_or("(none)");
        out.push(Check::new(
            format!("outcome == {}", self.outcome),
            Value::from(outcome),
            self.outcome == outcome,
            String::new(),
        ));

        let kinds = |list: &str| -> BTreeSet<String> {
            summary
                .get(list)
                .and_then(Value::as_array)
                .into_iter()
                .flatten()
                .filter_map(|f| f.get("kind").and_then(Value::as_str).map(String::from))
                .collect()
        };
        let faults = kinds("faults");
        let must: BTreeSet<String> = self.faults.iter().map(|k| k.to_string()).collect();
        let allowed: BTreeSet<String> = self.allow_faults.iter().map(|k| k.to_string()).collect();
        let missing: Vec<&String> = must.difference(&faults).collect();
        let unexpected: Vec<&String> = faults
            .iter()
            .filter(|k| !must.contains(*k) && !allowed.contains(*k))
            .collect();
        let mut why = Vec::new();
        if !missing.is_empty() {
            why.push(format!("missing {}", list(&missing)));
        }
        if !unexpected.is_empty() {
            why.push(format!("unexpected {}", list(&unexpected)));
        }
        let mut expectation = format!(
            "faults == [{}]",
            list(&self.faults.iter().map(|k| k.name()).collect::<Vec<_>>())
        );
        if !self.allow_faults.is_empty() {
            expectation += &format!(
                " (allowed: {})",
                list(
                    &self
                        .allow_faults
                        .iter()
                        .map(|k| k.name())
                        .collect::<Vec<_>>()
                )
            );
        }
        out.push(Check::new(
            expectation,
            Value::from(faults.iter().cloned().collect::<Vec<_>>()),
            why.is_empty(),
            why.join("; "),
        ));

        let warnings = kinds("warnings");
        let warning_list = || Value::from(warnings.iter().cloned().collect::<Vec<_>>());
        match &self.warnings {
            WarningRule::NotChecked => {}
            WarningRule::Exactly(want) => {
                let want: BTreeSet<String> = want.iter().cloned().collect();
                let ok = want == warnings;
                let why = if ok {
                    String::new()
                } else {
                    let miss: Vec<&String> = want.difference(&warnings).collect();
                    let extra: Vec<&String> = warnings.difference(&want).collect();
                    [
                        (!miss.is_empty()).then(|| format!("missing {}", list(&miss))),
                        (!extra.is_empty()).then(|| format!("unexpected {}", list(&extra))),
                    ]
                    .into_iter()
                    .flatten()
                    .collect::<Vec<_>>()
                    .join("; ")
                };
                out.push(Check::new(
                    format!("warnings == [{}]", list(&want.iter().collect::<Vec<_>>())),
                    warning_list(),
                    ok,
                    why,
                ));
            }
            WarningRule::Allow(allowed) => {
                let extra: Vec<&String> =
                    warnings.iter().filter(|w| !allowed.contains(w)).collect();
                out.push(Check::new(
                    format!(
                        "warnings within [{}]",
                        list(
                            &self
                                .allow_faults
                                .iter()
                                .map(|k| k.name())
                                .collect::<Vec<_>>()
                        )
                    ),
                    warning_list(),
                    extra.is_empty(),
                    if extra.is_empty() {
                        String::new()
                    } else {
                        format!("unexpected {}", list(&extra))
                    },
                ));
            }
        }

        let inprocess = summary.get("mode").and_then(Value::as_str) == Some("inprocess");
        for b in &self.bounds {
            let expectation = format!("{} {}", b.path, b.bound);
            let measured = lookup(summary, &b.path);
            let check = match measured {
                Some(Value::Number(n)) => {
                    let x = n.as_f64().unwrap_or(f64::NAN);
                    let ok = b.bound.holds(x);
                    Check::new(
                        expectation,
                        Value::Number(n.clone()),
                        ok,
                        if ok {
                            String::new()
                        } else {
                            format!("measured {x}")
                        },
                    )
                }
                // Inprocess runs have no real-time loops, hence no timing.
                None | Some(Value::Null) if inprocess && b.path.starts_with("timing.") => Check {
                    expectation,
                    measured: Value::Null,
                    status: CheckStatus::Skip,
                    message: "not applicable: no timing in inprocess mode".into(),
                },
                Some(Value::Null) => Check::new(
                    expectation,
                    Value::Null,
                    false,
                    format!(
                        "{} is null (not measured in this run: nothing to compare)",
                        b.path
                    ),
                ),
                None => Check::new(
                    expectation,
                    Value::Null,
                    false,
                    format!("{} is absent from summary.json", b.path),
                ),
                Some(other) => Check::new(
                    expectation,
                    other.clone(),
                    false,
                    format!("{} is not a number: {other}", b.path),
                ),
            };
            out.push(check);
        }
        out
    }
}

fn list<S: AsRef<str>>(items: &[S]) -> String {
    items
        .iter()
        .map(|s| format!("\"{}\"", s.as_ref()))
        .collect::<Vec<_>>()
        .join(", ")
}

/// A value at a dotted path of a JSON document.
pub fn lookup<'a>(doc: &'a Value, path: &str) -> Option<&'a Value> {
    let mut here = doc;
    for part in path.split('.') {
        here = match here {
            Value::Object(o) => o.get(part)?,
            Value::Null => return Some(here),
            _ => return None,
        };
    }
    Some(here)
}

fn parse_golden(
    file: &str,
    dir: &Path,
    v: &toml::Value,
    require: bool,
) -> Result<Golden, SpecError> {
    let err = |key: &str, reason: String| SpecError {
        file: file.to_string(),
        key: format!("expect.golden{key}"),
        reason,
    };
    let (shown, rel_tol, abs_tol) = match v {
        toml::Value::String(s) => (s.clone(), 0.0, 0.0),
        toml::Value::Table(t) => {
            for k in t.keys() {
                if !["path", "rel_tol", "abs_tol"].contains(&k.as_str()) {
                    return Err(err(
                        &format!(".{k}"),
                        "unknown key (expected path, rel_tol, abs_tol)".into(),
                    ));
                }
            }
            let path = t
                .get("path")
                .and_then(|p| p.as_str())
                .ok_or_else(|| err(".path", "missing: the recording to compare with".into()))?;
            let tol = |k: &str| -> Result<f64, SpecError> {
                match t.get(k) {
                    None => Ok(0.0),
                    Some(x) => {
                        let x = x
                            .as_float()
                            .or_else(|| x.as_integer().map(|i| i as f64))
                            .ok_or_else(|| {
                                err(&format!(".{k}"), format!("expected a number, got {x}"))
                            })?;
                        if x.is_finite() && x >= 0.0 {
                            Ok(x)
                        } else {
                            Err(err(&format!(".{k}"), format!("must be >= 0, got {x}")))
                        }
                    }
                }
            };
            (path.to_string(), tol("rel_tol")?, tol("abs_tol")?)
        }
        other => {
            return Err(err(
                "",
                format!("expected a path or {{ path, rel_tol, abs_tol }}, got {other}"),
            ))
        }
    };
    let path = dir.join(&shown);
    if require && !path.is_file() {
        return Err(err(
            "",
            format!(
                "{}: no such file (rig test --update-golden writes it)",
                path.display()
            ),
        ));
    }
    Ok(Golden {
        shown,
        path,
        rel_tol,
        abs_tol,
    })
}

impl Expectations {
    /// What the assessments of [`crate::assess`] are asked to judge: the
    /// signal assessments, the baseline and, for a test, its timing budget.
    pub fn asked(&self, options: &TestOptions) -> crate::assess::run::Asked {
        crate::assess::run::Asked {
            signals: self.signals.clone(),
            baseline: self.baseline.clone(),
            timing: Some(options.timing.clone().unwrap_or_default()),
        }
    }
}

/// A bound (or a table of them, `[expect.timing.plant]`) under `key`.
fn collect_bounds(
    file: &str,
    key: &str,
    v: &toml::Value,
    out: &mut Vec<FigureBound>,
) -> Result<(), SpecError> {
    let err = |reason: String| SpecError {
        file: file.to_string(),
        key: format!("expect.{key}"),
        reason,
    };
    if let toml::Value::Table(t) = v {
        // A dotted key without quotes is a nested table in TOML.
        for (k, v) in t {
            collect_bounds(file, &format!("{key}.{k}"), v, out)?;
        }
        return Ok(());
    }
    let path = resolve_path(key);
    match summary_shape().at(&path) {
        None => return Err(err(unknown_reason(&path))),
        Some(Shape::Number) | Some(Shape::Open) => {}
        Some(Shape::Object(fields)) => {
            return Err(err(format!("{path} is an object in summary.json: bound one of its figures ({})", fields.keys().map(|k| format!("{path}.{k}")).collect::<Vec<_>>().join(", "))));
        }
        Some(_) => return Err(err(format!("{path} is not a number in summary.json (outcome, faults and warnings have keys of their own)"))),
    }
    let bound = match v {
        toml::Value::String(s) => Bound::parse(s).map_err(err)?,
        toml::Value::Integer(i) => Bound::Eq { value: *i as f64 },
        toml::Value::Float(x) if x.is_finite() => Bound::Eq { value: *x },
        other => {
            return Err(err(format!(
                "expected a bound such as \"< 0.2\", got {other}"
            )))
        }
    };
    out.push(FigureBound {
        key: key.to_string(),
        path,
        bound,
    });
    Ok(())
}

/// A bare metric name means `metrics.<name>`.
pub fn resolve_path(key: &str) -> String {
    if !key.contains('.') && summary_shape().at(&format!("metrics.{key}")).is_some() {
        format!("metrics.{key}")
    } else {
        key.to_string()
    }
}

fn unknown_reason(path: &str) -> String {
    let known = summary_shape().number_paths("");
    let nearest = known
        .iter()
        .filter(|k| !k.starts_with("parameters."))
        .map(|k| {
            (
                edit_distance(k, path).min(edit_distance(k.rsplit('.').next().unwrap_or(k), path)),
                k,
            )
        })
        .min();
    let hint = match nearest {
        Some((d, k)) if d <= 4 => format!("; did you mean {k}?"),
        _ => String::new(),
    };
    format!("unknown key: {path} is not a figure of summary.json (a metric name, or a dotted path such as timing.plant.deadline_misses){hint}")
}

fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut row: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut prev = row[0];
        row[0] = i + 1;
        for j in 0..b.len() {
            let cur = row[j + 1];
            row[j + 1] = if ca == b[j] {
                prev
            } else {
                1 + prev.min(row[j]).min(row[j + 1])
            };
            prev = cur;
        }
    }
    row[b.len()]
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CheckStatus {
    Pass,
    Fail,
    /// Not applicable to this run (timing in inprocess mode).
    Skip,
    /// The run did not reach what decides it (cut short, killed, Ctrl-C).
    Inconclusive,
    /// The run's own timing broke the test's assumptions (`[test.timing]`).
    Invalid,
}

/// One expectation checked against one run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Check {
    /// e.g. "metrics.accel_p2p_first_mps2 < 0.2".
    pub expectation: String,
    /// What the run measured.
    pub measured: Value,
    pub status: CheckStatus,
    /// Why it failed (or was skipped).
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub message: String,
}

impl CheckStatus {
    pub fn label(self) -> &'static str {
        match self {
            CheckStatus::Pass => "PASS",
            CheckStatus::Fail => "FAIL",
            CheckStatus::Skip => "SKIP",
            CheckStatus::Inconclusive => "INCONCLUSIVE",
            CheckStatus::Invalid => "INVALID",
        }
    }
}

impl Check {
    pub fn new(expectation: String, measured: Value, ok: bool, message: String) -> Check {
        Check {
            expectation,
            measured,
            status: if ok {
                CheckStatus::Pass
            } else {
                CheckStatus::Fail
            },
            message,
        }
    }

    /// "expectation: measured VALUE (why)".
    pub fn describe(&self) -> String {
        let mut s = format!("{}: measured {}", self.expectation, self.measured);
        if !self.message.is_empty() && !self.message.starts_with("measured ") {
            s += &format!(" ({})", self.message);
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<Expectations, SpecError> {
        let t: toml::Table = toml::from_str(text).unwrap();
        Expectations::parse("t.toml", Path::new("."), &t, true)
    }

    #[test]
    fn margins_are_signed_distances_to_the_bound() {
        let m = |b: &str, x: f64| Bound::parse(b).unwrap().margin(x);
        assert_eq!(m("< 0.2", 0.15), 0.2 - 0.15);
        assert_eq!(m("< 0.2", 0.3), 0.2 - 0.3);
        assert_eq!(m(">= 5", 7.0), 2.0);
        assert_eq!(m("1..3", 1.5), 0.5);
        assert_eq!(m("1..3", 3.5), -0.5);
        assert_eq!(m("2 +- 0.5", 2.25), 0.25);
        assert_eq!(m("== 4", 4.0), 0.0);
        assert_eq!(m("== 4", 5.0), -1.0);
        assert_eq!(m("!= 4", 5.0), 1.0);
        // The sign agrees with `holds` away from the edges.
        for (b, x) in [
            ("< 0.2", 0.1),
            ("< 0.2", 0.25),
            ("1..3", 0.0),
            ("2 +- 0.5", 3.0),
        ] {
            let bound = Bound::parse(b).unwrap();
            assert_eq!(bound.margin(x) > 0.0, bound.holds(x), "{b} at {x}");
        }
        assert_eq!(Bound::parse("<= 10").unwrap().scale(), 10.0);
        assert_eq!(Bound::parse("<= 0").unwrap().scale(), 1.0);
        assert_eq!(Bound::parse("1..3").unwrap().scale(), 1.0);
    }

    #[test]
    fn bounds_parse_and_hold() {
        let cases = [
            ("< 0.2", 0.1, true),
            ("< 0.2", 0.2, false),
            ("<= 10", 10.0, true),
            ("> 1", 1.0, false),
            (">=1", 1.0, true),
            ("== 0", 0.0, true),
            ("!= 0", 0.0, false),
            ("0.1..0.3", 0.3, true),
            ("0.1..0.3", 0.31, false),
            ("1.2 +- 0.1", 1.29, true),
            ("1.2 ± 0.1", 1.31, false),
            ("3", 3.0, true),
            ("-1e-3 .. 2e-3", 0.0, true),
            ("in 1..2", 1.5, true),
        ];
        for (text, x, want) in cases {
            let b = Bound::parse(text).unwrap_or_else(|e| panic!("{text}: {e}"));
            assert_eq!(b.holds(x), want, "{text} with {x}");
            assert_eq!(
                Bound::parse(&b.to_string()).map(|b2| b2.holds(x)),
                Ok(want),
                "Display of {text} parses back"
            );
        }
        for bad in ["", "<", "< abc", "~ 3", "3..1", "1 +- -1", "< inf", "<< 2"] {
            assert!(Bound::parse(bad).is_err(), "{bad:?} should be malformed");
        }
    }

    #[test]
    fn keys_resolve_against_the_summary_schema() {
        let e = parse(
            r#"
            accel_p2p_first_mps2 = "< 0.2"
            "timing.plant.deadline_misses" = "<= 10"
            "timing.e2e_latency_us.p99" = "< 5000"
            timing.controller.cycles = ">= 1"
            "trace.dropped" = 0
            lockup_time_s = "< 1.5"
            final_slip_rad_s = "< 1"
            engine_flare_rad_s = "< 50"
            faults = ["failsafe"]
            warnings = []
        "#,
        )
        .unwrap();
        let paths: Vec<&str> = e.bounds.iter().map(|b| b.path.as_str()).collect();
        assert_eq!(
            paths,
            [
                "metrics.accel_p2p_first_mps2",
                "metrics.engine_flare_rad_s",
                "metrics.final_slip_rad_s",
                "metrics.lockup_time_s",
                "timing.controller.cycles",
                "timing.e2e_latency_us.p99",
                "timing.plant.deadline_misses",
                "trace.dropped",
            ]
        );
        assert_eq!(e.faults, ["failsafe"]);
        assert_eq!(e.warnings, WarningRule::Exactly(vec![]));
        assert_eq!(e.outcome, "completed");
    }

    #[test]
    fn bad_expectations_name_the_key() {
        let cases = [
            (
                "accel_p2p_frist_mps2 = \"< 0.2\"",
                "expect.accel_p2p_frist_mps2",
                "did you mean metrics.accel_p2p_first_mps2",
            ),
            (
                "\"timing.plant.misses\" = \"< 1\"",
                "expect.timing.plant.misses",
                "unknown key",
            ),
            (
                "\"timing.e2e_latency_us\" = \"< 1\"",
                "expect.timing.e2e_latency_us",
                "timing.e2e_latency_us.p99",
            ),
            ("scenario = \"< 1\"", "expect.scenario", "not a number"),
            (
                "accel_p2p_first_mps2 = \"about 3\"",
                "expect.accel_p2p_first_mps2",
                "malformed bound",
            ),
            (
                "accel_p2p_first_mps2 = true",
                "expect.accel_p2p_first_mps2",
                "expected a bound",
            ),
            ("outcome = \"fine\"", "expect.outcome", "completed"),
            ("faults = \"failsafe\"", "expect.faults", "array of strings"),
            (
                "faults = [\"failsaf\"]",
                "expect.faults",
                "unknown fault kind \"failsaf\"",
            ),
            (
                "allow_faults = [\"kill\"]",
                "expect.allow_faults",
                "known: died, killed",
            ),
            (
                "warnings = []\nallow_warnings = []",
                "expect.allow_warnings",
                "not both",
            ),
            (
                "golden = \"nope/missing.rrd\"",
                "expect.golden",
                "no such file",
            ),
            (
                "golden = { path = \"x.rrd\", tol = 1 }",
                "expect.golden.tol",
                "unknown key",
            ),
            (
                "allow_warnings = [\"limit-cycles\"]",
                "expect.allow_warnings",
                "unknown warning kind",
            ),
        ];
        for (text, key, reason) in cases {
            let e = parse(text).expect_err(text);
            assert_eq!(e.file, "t.toml");
            assert_eq!(e.key, key, "{text}: {e}");
            assert!(e.reason.contains(reason), "{text}: {e}");
            assert!(!e.to_string().contains('\n'));
        }
    }

    fn summary(mode: &str) -> Value {
        serde_json::json!({
            "outcome": "completed", "mode": mode,
            "metrics": { "accel_p2p_first_mps2": 0.15, "shuffle_freq_hz": null },
            "timing": if mode == "inprocess" { Value::Null } else { serde_json::json!({"plant": {"deadline_misses": 12}}) },
            "faults": [ {"kind": "killed"}, {"kind": "failsafe"}, {"kind": "failsafe"} ],
            "warnings": [ {"kind": "limit-cycle", "detail": "x"} ],
        })
    }

    fn statuses(e: &Expectations, s: &Value) -> Vec<(String, CheckStatus)> {
        e.check(s)
            .into_iter()
            .map(|c| (c.expectation, c.status))
            .collect()
    }

    #[test]
    fn checks_against_a_summary() {
        let e = parse(
            r#"
            accel_p2p_first_mps2 = "< 0.2"
            shuffle_freq_hz = "< 3"
            "timing.plant.deadline_misses" = "<= 10"
            faults = ["failsafe"]
            allow_faults = ["killed"]
            allow_warnings = ["limit-cycle"]
        "#,
        )
        .unwrap();
        let checks = e.check(&summary("lockstep"));
        let by = |x: &str| {
            checks
                .iter()
                .find(|c| c.expectation.starts_with(x))
                .unwrap_or_else(|| panic!("{x}: {checks:#?}"))
        };
        assert_eq!(by("outcome").status, CheckStatus::Pass);
        assert_eq!(by("faults").status, CheckStatus::Pass, "{:?}", by("faults"));
        assert_eq!(by("warnings").status, CheckStatus::Pass);
        assert_eq!(by("metrics.accel_p2p_first_mps2").status, CheckStatus::Pass);
        let null = by("metrics.shuffle_freq_hz");
        assert_eq!(null.status, CheckStatus::Fail);
        assert!(null.message.contains("is null"), "{null:?}");
        let misses = by("timing.plant.deadline_misses");
        assert_eq!(
            (misses.status, misses.measured.clone()),
            (CheckStatus::Fail, Value::from(12))
        );
        assert_eq!(
            misses.describe(),
            "timing.plant.deadline_misses <= 10: measured 12"
        );
        // Inprocess: no timing, so the timing bound is not applicable.
        let checks = e.check(&summary("inprocess"));
        assert_eq!(
            checks
                .iter()
                .find(|c| c.expectation.starts_with("timing."))
                .unwrap()
                .status,
            CheckStatus::Skip
        );

        let strict = parse("faults = [\"failsafe\"]\nwarnings = []").unwrap();
        let st = statuses(&strict, &summary("lockstep"));
        assert!(
            st.contains(&("faults == [\"failsafe\"]".into(), CheckStatus::Fail)),
            "{st:?}"
        );
        assert!(
            st.contains(&("warnings == []".into(), CheckStatus::Fail)),
            "{st:?}"
        );
        let halted = parse("outcome = \"halted\"").unwrap();
        assert_eq!(
            halted.check(&summary("lockstep"))[0].status,
            CheckStatus::Fail
        );
    }

    /// A run whose external ECU was refused fails a default `[expect]`
    /// (outcome and faults), and can be expected on purpose.
    #[test]
    fn a_refused_external_run_fails_the_default_expectations() {
        let refused = serde_json::json!({
            "outcome": "refused", "mode": "lockstep", "metrics": {},
            "faults": [ {"kind": "failsafe"}, {"kind": "external-refused"} ],
            "warnings": [],
        });
        let default = parse("accel_p2p_first_mps2 = \"< 9\"").unwrap();
        let st = statuses(&default, &refused);
        assert!(
            st.contains(&("outcome == completed".into(), CheckStatus::Fail)),
            "{st:?}"
        );
        assert!(
            st.iter()
                .any(|(e, s)| e.starts_with("faults") && *s == CheckStatus::Fail),
            "{st:?}"
        );
        let expected = parse(
            "outcome = \"refused\"\nfaults = [\"failsafe\", \"external-refused\"]\nwarnings = []",
        )
        .unwrap();
        let st = statuses(&expected, &refused);
        assert!(st.iter().all(|(_, s)| *s != CheckStatus::Fail), "{st:?}");
    }

    #[test]
    fn test_options_validate() {
        let t = |s: &str| TestOptions::parse("t.toml", Some(&toml::from_str(s).unwrap()));
        assert_eq!(
            t("mode = \"lockstep\"\nkill = \"controller@6.05\"")
                .unwrap()
                .mode(),
            Mode::Lockstep
        );
        assert_eq!(
            TestOptions::parse("t.toml", None).unwrap().mode(),
            Mode::Realtime
        );
        for (text, key) in [
            ("mode = \"fast\"", "test.mode"),
            ("kill = \"ecu@1\"", "test.kill"),
            ("kill = \"controller@-1\"", "test.kill"),
            ("mode = \"inprocess\"\nkill = \"controller@1\"", "test.kill"),
            ("restart_after = 0.5", "test.restart_after"),
            ("on_death = \"panic\"", "test.on_death"),
            ("retries = 3", "test.retries"),
        ] {
            assert_eq!(t(text).expect_err(text).key, key, "{text}");
        }
    }
}
