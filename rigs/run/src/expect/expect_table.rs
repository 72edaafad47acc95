//! The `[expect]` table parsed and validated: outcome, fault and warning
//! kinds, bounds on figures of summary.json (checked against its schema),
//! a golden recording, signal assessments, a baseline.

use std::path::{Path, PathBuf};

use super::schema::{summary_shape, Shape};
use super::{Bound, FigureBound, TestOptions};
use crate::assess::baseline::Baseline;
use crate::assess::Assessment;
use crate::spec::SpecError;
use crate::summary::{FaultKind, Outcome};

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
            return Err(expect_err(
                file,
                "allow_warnings",
                "give either warnings (exactly these) or allow_warnings (at most these), not both"
                    .into(),
            ));
        }
        for (key, v) in table {
            match key.as_str() {
                "outcome" => e.outcome = parse_outcome(file, key, v)?,
                "faults" => e.faults = parse_fault_kinds(file, key, v)?,
                "allow_faults" => e.allow_faults = parse_fault_kinds(file, key, v)?,
                "warnings" | "allow_warnings" => e.warnings = parse_warning_rule(file, key, v)?,
                "golden" => e.golden = Some(parse_golden(file, dir, v, require_golden)?),
                "signal" => e.signals = crate::assess::parse_list(file, v)?,
                "baseline" => e.baseline = Some(Baseline::parse(file, dir, v, require_golden)?),
                _ => collect_bounds(file, key, v, &mut e.bounds)?,
            }
        }
        Ok(e)
    }
}

/// A problem with `expect.<key>` of `file`.
fn expect_err(file: &str, key: &str, reason: String) -> SpecError {
    SpecError {
        file: file.to_string(),
        key: format!("expect.{key}"),
        reason,
    }
}

/// `expect.<key>` as an array of strings.
fn strings(file: &str, key: &str, v: &toml::Value) -> Result<Vec<String>, SpecError> {
    let err = |key: &str, reason: String| expect_err(file, key, reason);
    let arr = v
        .as_array()
        .ok_or_else(|| err(key, format!("expected an array of strings, got {v}")))?;
    arr.iter()
        .map(|s| {
            s.as_str()
                .map(String::from)
                .ok_or_else(|| err(key, format!("expected an array of strings, got {s} in it")))
        })
        .collect()
}

/// `outcome = "<outcome>"`.
fn parse_outcome(file: &str, key: &str, v: &toml::Value) -> Result<Outcome, SpecError> {
    let err = |key: &str, reason: String| expect_err(file, key, reason);
    let o = v
        .as_str()
        .ok_or_else(|| err(key, format!("expected a string, got {v}")))?;
    Outcome::parse(o).ok_or_else(|| {
        err(
            key,
            format!(
                "expected one of {}, got \"{o}\"",
                Outcome::ALL.map(Outcome::name).join(", ")
            ),
        )
    })
}

/// `faults` / `allow_faults = ["<kind>", ...]`.
fn parse_fault_kinds(file: &str, key: &str, v: &toml::Value) -> Result<Vec<FaultKind>, SpecError> {
    let err = |key: &str, reason: String| expect_err(file, key, reason);
    strings(file, key, v)?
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
        .collect()
}

/// `warnings` (exactly these kinds) / `allow_warnings` (at most these).
fn parse_warning_rule(file: &str, key: &str, v: &toml::Value) -> Result<WarningRule, SpecError> {
    let kinds = strings(file, key, v)?;
    if let Some(k) = kinds
        .iter()
        .find(|k| !crate::metrics::warning::ALL.contains(&k.as_str()))
    {
        return Err(expect_err(
            file,
            key,
            format!(
                "unknown warning kind \"{k}\" (known: {})",
                crate::metrics::warning::ALL.join(", ")
            ),
        ));
    }
    Ok(if key == "warnings" {
        WarningRule::Exactly(kinds)
    } else {
        WarningRule::Allow(kinds)
    })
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
