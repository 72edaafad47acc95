//! Collecting a suite: the scenario files that have expectations, sorted,
//! each resolved and its `[expect]`/`[test]` tables read before anything runs.

use std::path::{Path, PathBuf};

use rig_run::expect::{parse_tables, Expectations, TestOptions};
use rig_run::spec::SpecError;

/// One scenario file with expectations, validated.
#[derive(Debug, Clone)]
pub struct TestCase {
    /// The path as collected (the test's name in every report).
    pub id: String,
    pub path: PathBuf,
    /// Position in the sorted suite.
    pub index: usize,
    pub scenario: String,
    pub controller: String,
    pub expect: Expectations,
    pub options: TestOptions,
}

fn file_error(file: &Path, reason: String) -> SpecError {
    SpecError {
        file: file.display().to_string(),
        key: "(file)".into(),
        reason,
    }
}

/// Whether a TOML file has an `[expect]` table (unreadable or invalid TOML
/// is an error: the suite must not silently lose a test).
fn has_expectations(path: &Path) -> Result<bool, SpecError> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| file_error(path, plant_rt::params::one_line(&e.to_string())))?;
    let doc: toml::Table = toml::from_str(&text).map_err(|e| {
        let pe = plant_rt::params::toml_error(&text, &e);
        SpecError {
            file: path.display().to_string(),
            key: pe.key,
            reason: pe.reason,
        }
    })?;
    Ok(doc.contains_key("expect"))
}

/// Every scenario file with expectations under `paths` (files, or folders
/// searched recursively for `*.toml`), sorted, without duplicates. A file
/// named explicitly must have an `[expect]` table.
pub fn collect(paths: &[PathBuf]) -> Result<Vec<PathBuf>, SpecError> {
    let mut found = Vec::new();
    for p in paths {
        if p.is_dir() {
            let mut stack = vec![p.clone()];
            while let Some(dir) = stack.pop() {
                let rd = std::fs::read_dir(&dir)
                    .map_err(|e| file_error(&dir, plant_rt::params::one_line(&e.to_string())))?;
                for entry in rd.flatten() {
                    let path = entry.path();
                    let hidden = entry.file_name().to_string_lossy().starts_with('.');
                    if hidden {
                        continue;
                    }
                    if path.is_dir() {
                        stack.push(path);
                    } else if path.extension().is_some_and(|x| x == "toml")
                        && has_expectations(&path)?
                    {
                        found.push(path);
                    }
                }
            }
        } else if p.is_file() {
            if !has_expectations(p)? {
                return Err(SpecError {
                    file: p.display().to_string(),
                    key: "expect".into(),
                    reason: "no [expect] table: rig test runs scenarios with expectations".into(),
                });
            }
            found.push(p.clone());
        } else {
            return Err(file_error(p, "no such file or folder".into()));
        }
    }
    let mut ids: Vec<(String, PathBuf)> = found.into_iter().map(|p| (id_of(&p), p)).collect();
    ids.sort();
    ids.dedup_by(|a, b| a.0 == b.0);
    Ok(ids.into_iter().map(|(_, p)| p).collect())
}

/// The test's name: its path without a leading `./`.
pub fn id_of(p: &Path) -> String {
    let s = p.display().to_string();
    s.strip_prefix("./").map(String::from).unwrap_or(s)
}

/// Resolve (validate) a scenario file and read its expectations.
pub fn load(
    path: &Path,
    index: usize,
    sets: &[String],
    require_golden: bool,
) -> Result<TestCase, SpecError> {
    let file = path.display().to_string();
    let spec = rig_run::expect::resolve(&file, None, sets)?;
    let text = std::fs::read_to_string(path).map_err(|e| file_error(path, e.to_string()))?;
    let doc: toml::Table = toml::from_str(&text)
        .map_err(|e| file_error(path, plant_rt::params::one_line(&e.to_string())))?;
    let table = |k: &str| doc.get(k).and_then(|v| v.as_table());
    let (expect, options) = parse_tables(&file, table("expect"), table("test"), require_golden)?
        .ok_or_else(|| SpecError {
            file: file.clone(),
            key: "expect".into(),
            reason: "no [expect] table".into(),
        })?;
    Ok(TestCase {
        id: id_of(path),
        path: path.to_path_buf(),
        index,
        scenario: spec.0.scenario,
        controller: spec.0.controller,
        expect,
        options,
    })
}
