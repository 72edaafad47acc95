//! `rig test --mode realtime --against lockstep`: every margin of a test both
//! ways (realtime timing vs ideal timing), in the terminal table, the JSON
//! report and JUnit properties; the lockstep side equals a separate
//! lockstep run's margins exactly (lockstep is deterministic).

use std::time::Duration;

use clutch_hil_tests::{repo, rig_within};
use serde_json::Value;

fn run(args: &[&str]) -> (i32, String, Value, String) {
    let tmp = tempfile::tempdir().unwrap();
    let json = tmp.path().join("r.json");
    let junit = tmp.path().join("r.xml");
    let file = repo().join("rigs/hil/tip-in-requirements.toml");
    let mut all: Vec<String> = vec!["test".into(), file.display().to_string()];
    all.extend(args.iter().map(|s| s.to_string()));
    all.extend([
        "--out".into(),
        tmp.path().join("runs").display().to_string(),
        "--json".into(),
        json.display().to_string(),
        "--junit".into(),
        junit.display().to_string(),
    ]);
    let refs: Vec<&str> = all.iter().map(String::as_str).collect();
    let (code, stdout, stderr) = rig_within(&refs, Duration::from_secs(600));
    let report = serde_json::from_str(
        &std::fs::read_to_string(&json).unwrap_or_else(|e| panic!("{e}: {stdout}{stderr}")),
    )
    .unwrap();
    (
        code,
        stdout,
        report,
        std::fs::read_to_string(&junit).unwrap(),
    )
}

#[test]
fn against_lockstep_gives_every_margin_both_ways() {
    let (code, stdout, rt, junit) = run(&["--mode", "realtime", "--against", "lockstep"]);
    // A realtime verdict may be INVALID on a noisy machine (exit 3); the
    // comparison is there either way.
    assert!(code == 0 || code == 3, "{stdout}");
    let (code, stdout_ls, ls, _) = run(&["--mode", "lockstep"]);
    assert_eq!(code, 0, "{stdout_ls}");

    let t = &rt["tests"][0];
    let a = &t["against"];
    assert_eq!(a["mode"], "lockstep");
    let pairs = a["margins"].as_array().unwrap();
    let separate = ls["tests"][0]["margins"].as_array().unwrap();
    // Every check the lockstep run has a margin for is paired (the
    // realtime-only timing checks have none in lockstep).
    assert_eq!(pairs.len(), separate.len(), "{a}");
    for p in pairs {
        let check = p["check"].as_str().unwrap();
        let s = separate
            .iter()
            .find(|s| s["check"] == check)
            .unwrap_or_else(|| panic!("{check}"));
        assert_eq!(
            p["against"], s["margin"],
            "{check}: the lockstep margin is a lockstep run's"
        );
        let own = t["margins"]
            .as_array()
            .unwrap()
            .iter()
            .find(|m| m["check"] == check)
            .unwrap();
        assert_eq!(
            p["margin"], own["margin"],
            "{check}: the realtime margin is the test's own"
        );
        let d = p["margin"].as_f64().unwrap() - p["against"].as_f64().unwrap();
        // (serde_json reads floats to within an ulp: compare as numbers.)
        let diff = p["difference"].as_f64().unwrap();
        assert!(
            (diff - d).abs() <= 1e-12 * d.abs().max(1e-300) + 1e-300,
            "{check}: {diff} vs {d}"
        );
        let sensitive = p["timing_sensitive"].as_bool().unwrap();
        assert_eq!(sensitive, p["share"].as_f64().unwrap() > 0.1);
        assert_eq!(
            a["timing_sensitive"]
                .as_array()
                .unwrap()
                .iter()
                .any(|c| c == check),
            sensitive
        );
        let escaped = rig_tools::suite::junit::escape(check);
        assert!(
            junit.contains(&format!("name=\"margin.lockstep.{escaped}\"")),
            "{check}"
        );
    }
    assert!(pairs
        .iter()
        .any(|p| p["check"].as_str().unwrap().starts_with("damped")));
    assert!(
        stdout.contains("margins in realtime vs lockstep"),
        "{stdout}"
    );
}

#[test]
fn against_realtime_is_refused() {
    let (code, _, stderr) = rig_within(
        &[
            "test",
            &repo()
                .join("rigs/hil/tip-in-requirements.toml")
                .display()
                .to_string(),
            "--against",
            "realtime",
        ],
        Duration::from_secs(60),
    );
    assert_eq!(code, 2, "{stderr}");
    assert!(stderr.contains("--against"), "{stderr}");
}
