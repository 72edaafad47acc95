//! `rig test merge`: partial reports (JSON or JUnit, one per partition)
//! joined into one.

use std::path::Path;
use std::process::ExitCode;

use super::partition::Partition;
use super::report::{Counts, SuiteReport, TestResult, FORMAT};
use super::{check_writable, finish, junit, MergeRequest};
use rig_run::error::bad;

/// Read one partial report, JSON or JUnit (by its first character).
pub fn read_report(path: &Path) -> anyhow::Result<SuiteReport> {
    let text =
        std::fs::read_to_string(path).map_err(|e| bad(format!("{}: {e}", path.display())))?;
    if text.trim_start().starts_with('<') {
        junit::parse(&text).map_err(|e| {
            bad(format!(
                "{}: not a JUnit report of rig test: {e}",
                path.display()
            ))
        })
    } else {
        let r: SuiteReport = serde_json::from_str(&text).map_err(|e| {
            bad(format!(
                "{}: not a JSON report of rig test: {}",
                path.display(),
                plant_rt::params::one_line(&e.to_string())
            ))
        })?;
        if r.format != FORMAT {
            return Err(bad(format!(
                "{}: format \"{}\", expected \"{FORMAT}\"",
                path.display(),
                r.format
            )));
        }
        Ok(r)
    }
}

/// Join partial reports: every test once, in suite order.
pub fn merge_reports(parts: &[(String, SuiteReport)]) -> anyhow::Result<SuiteReport> {
    let mut tests: Vec<TestResult> = Vec::new();
    let mut seen: std::collections::BTreeMap<String, &str> = Default::default();
    let mut partitions: Vec<Partition> = Vec::new();
    let mut suite_size = 0;
    for (name, r) in parts {
        for t in &r.tests {
            if let Some(other) = seen.insert(t.id.clone(), name) {
                return Err(bad(format!(
                    "{name}: test {} is also in {other} (overlapping partitions?)",
                    t.id
                )));
            }
            tests.push(t.clone());
        }
        partitions.extend(r.partition);
        partitions.extend(r.merged_partitions.iter().copied());
        suite_size = suite_size.max(r.suite_size);
    }
    partitions.sort_by_key(|p| (p.n, p.k));
    partitions.dedup();
    tests.sort_by(|a, b| (a.index, &a.id).cmp(&(b.index, &b.id)));
    let started_utc = parts
        .iter()
        .map(|(_, r)| r.started_utc.clone())
        .filter(|s| !s.is_empty())
        .min()
        .unwrap_or_default();
    Ok(SuiteReport {
        format: FORMAT.into(),
        partition: None,
        merged_partitions: partitions,
        suite_size,
        mode_override: parts.iter().find_map(|(_, r)| r.mode_override.clone()),
        started_utc,
        duration_s: parts.iter().map(|(_, r)| r.duration_s).sum(),
        counts: Counts::of(&tests),
        tests,
    })
}

/// Partitions of K/N not among `have` (if they all share one N).
pub fn missing_partitions(have: &[Partition]) -> Vec<Partition> {
    let Some(n) = have.first().map(|p| p.n) else {
        return vec![];
    };
    if have.iter().any(|p| p.n != n) {
        return vec![];
    }
    (1..=n)
        .map(|k| Partition { k, n })
        .filter(|p| !have.contains(p))
        .collect()
}

/// `rig test merge`.
pub fn merge(m: MergeRequest) -> anyhow::Result<ExitCode> {
    for p in [&m.junit, &m.json, &m.html].into_iter().flatten() {
        check_writable(p)?;
    }
    let parts: Vec<(String, SuiteReport)> = m
        .reports
        .iter()
        .map(|p| -> anyhow::Result<(String, SuiteReport)> {
            Ok((p.display().to_string(), read_report(p)?))
        })
        .collect::<anyhow::Result<_>>()?;
    let merged = merge_reports(&parts)?;
    let missing = missing_partitions(&merged.merged_partitions);
    if !missing.is_empty() {
        eprintln!(
            "warning: partitions missing from the merge: {}",
            missing
                .iter()
                .map(|p| p.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    if merged.tests.len() < merged.suite_size && missing.is_empty() {
        eprintln!(
            "warning: the merged reports hold {} of the suite's {} tests",
            merged.tests.len(),
            merged.suite_size
        );
    }
    finish(&merged, &m.json, &m.junit, &m.html, None)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::suite::report::Status;

    fn part(k: usize, n: usize, ids: &[(&str, usize, Status)]) -> SuiteReport {
        let tests: Vec<TestResult> = ids
            .iter()
            .map(|(id, index, status)| TestResult {
                id: id.to_string(),
                index: *index,
                scenario: "s".into(),
                controller: "c".into(),
                mode: "inprocess".into(),
                status: *status,
                duration_s: 1.0,
                run_dir: None,
                failures: vec![],
                checks: vec![],
                metrics: serde_json::Value::Null,
                attempts: vec![],
                worst_margin: None,
                margins: vec![],
                against: None,
            })
            .collect();
        SuiteReport {
            format: FORMAT.into(),
            partition: Some(Partition { k, n }),
            merged_partitions: vec![],
            suite_size: 5,
            mode_override: None,
            started_utc: format!("2026-12-15T00:00:0{k}Z"),
            duration_s: 2.0,
            counts: Counts::of(&tests),
            tests,
        }
    }

    #[test]
    fn merge_joins_in_suite_order_and_rejects_overlaps() {
        let a = part(
            1,
            2,
            &[
                ("a", 0, Status::Pass),
                ("c", 2, Status::Fail),
                ("e", 4, Status::Pass),
            ],
        );
        let b = part(2, 2, &[("b", 1, Status::Flaky), ("d", 3, Status::Pass)]);
        let m =
            merge_reports(&[("b.json".into(), b.clone()), ("a.json".into(), a.clone())]).unwrap();
        assert_eq!(
            m.tests.iter().map(|t| t.id.as_str()).collect::<Vec<_>>(),
            ["a", "b", "c", "d", "e"]
        );
        assert_eq!(
            m.counts,
            Counts {
                total: 5,
                passed: 3,
                flaky: 1,
                failed: 1,
                errors: 0,
                skipped: 0,
                invalid: 0,
                inconclusive: 0,
            }
        );
        assert_eq!(
            m.merged_partitions,
            [Partition { k: 1, n: 2 }, Partition { k: 2, n: 2 }]
        );
        assert!(missing_partitions(&m.merged_partitions).is_empty());
        assert_eq!(m.duration_s, 4.0);
        assert_eq!(m.started_utc, "2026-12-15T00:00:01Z");
        assert!(!m.all_passed());
        assert_eq!(
            missing_partitions(&[Partition { k: 2, n: 3 }]),
            [Partition { k: 1, n: 3 }, Partition { k: 3, n: 3 }]
        );
        let e =
            merge_reports(&[("a.json".into(), a.clone()), ("again.json".into(), a)]).unwrap_err();
        assert!(e.to_string().contains("overlapping"), "{e}");
    }
}
