//! The smallest failing case as a scenario file `rig test` runs: the
//! searched scenario as written, with the case's values set in it, the
//! `[search]` table removed, `[test] mode = "lockstep"` (deterministic: the
//! failure reproduces on the real processes) and the same `[expect]`.

use std::path::Path;

use rig_run::spec::{apply_sets, scenario_document, SpecError};

/// What the header of the file says about where it came from.
pub struct Provenance<'a> {
    pub command: &'a str,
    pub values: &'a [String],
    pub failures: &'a [String],
}

/// The scenario text of the case.
pub fn case_toml(
    scenario: &str,
    controller: Option<&str>,
    sets: &[String],
    why: &Provenance,
) -> Result<String, SpecError> {
    let (file, mut doc, _) = scenario_document(scenario)?;
    apply_sets(&mut doc, sets)?;
    let table = doc.as_table_mut().ok_or_else(|| SpecError {
        file: file.clone(),
        key: "(file)".into(),
        reason: "not a TOML table".into(),
    })?;
    if let Some(c) = controller {
        let ctrl = table
            .entry("controller")
            .or_insert_with(|| toml::Value::Table(Default::default()));
        if let Some(t) = ctrl.as_table_mut() {
            t.insert("name".into(), toml::Value::String(c.into()));
        }
    }
    table.remove("search");
    let mut dropped_golden = false;
    if let Some(expect) = table.get_mut("expect").and_then(toml::Value::as_table_mut) {
        // Golden paths are relative to the searched file: not this one's.
        dropped_golden = expect.remove("golden").is_some();
    }
    let test = table
        .entry("test")
        .or_insert_with(|| toml::Value::Table(Default::default()));
    if let Some(t) = test.as_table_mut() {
        t.insert("mode".into(), toml::Value::String("lockstep".into()));
    }
    if let Some(name) = table.get("name").and_then(toml::Value::as_str) {
        let name = format!("{name}-search-case");
        table.insert("name".into(), toml::Value::String(name));
    }
    // Not `to_string_pretty`: it spreads `[[6.0, 10.0], ...]` over lines.
    let body = toml::to_string(&doc).map_err(|e| SpecError {
        file,
        key: "(file)".into(),
        reason: e.to_string(),
    })?;
    let mut head = format!(
        "# The smallest failing case `{}` found (shrunk):\n",
        why.command
    );
    for v in why.values {
        head += &format!("#   {v}\n");
    }
    for f in why.failures {
        head += &format!("# fails: {f}\n");
    }
    if dropped_golden {
        head +=
            "# (the searched file's golden comparison is left out: its path was relative to it)\n";
    }
    head += "# `rig test` on this file reproduces the failure in lockstep.\n\n";
    Ok(head + &body)
}

/// Writes the case atomically.
pub fn write(path: &Path, text: &str) -> anyhow::Result<()> {
    hil_bus::files::write_atomic(path, text.as_bytes())?;
    Ok(())
}
