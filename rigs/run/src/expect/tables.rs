//! Reading a scenario's `[expect]` and `[test]` tables: validated when the
//! scenario resolves, so a malformed table is bad input before anything runs.

use std::path::Path;

use super::{Expectations, TestOptions};
use crate::spec::{RunSpec, SpecError};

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
