//! `rig test`: the real `rig` binary on scenario files with `[expect]`
//! (the shipped suite in `rigs/hil/` and small suites written here), its
//! exit codes, table, JSON and JUnit reports (parsed back with quick-xml),
//! partitions and `rig test merge`.
//!
//! Build the binaries first: `cargo build --release --workspace --bins`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::ExitStatus;
use std::time::Duration;

use clutch_hil_tests::{bin, run_binary};
use quick_xml::events::Event;
use serde_json::Value;

const TIMEOUT: Duration = Duration::from_secs(600);

fn rig(args: &[&str]) -> (ExitStatus, String, String) {
    run_binary(&bin("rig"), args, TIMEOUT)
}

fn shipped_suite() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../rigs/hil")
        .canonicalize()
        .expect("rigs/hil exists")
}

fn s(p: &Path) -> String {
    p.display().to_string()
}

/// A scenario file: a 3 s tip-in (step at 1 s) in process, plus `extra`.
fn scenario(dir: &Path, name: &str, controller: &str, extra: &str) -> PathBuf {
    let p = dir.join(format!("{name}.toml"));
    std::fs::write(
        &p,
        format!(
            "name = \"{name}\"\n[drive]\ngear = 2\nduration_s = 3.0\nengine_torque = [[1.0, 10.0], [1.1, 90.0]]\n\
             [controller]\nname = \"{controller}\"\n[test]\nmode = \"inprocess\"\n{extra}\n"
        ),
    )
    .unwrap();
    p
}

/// One `<testcase>` of a JUnit file, as a CI tool sees it.
#[derive(Debug, Default)]
struct Case {
    attrs: BTreeMap<String, String>,
    properties: BTreeMap<String, String>,
    /// failure / error / skipped / flakyFailure / rerunFailure: their messages.
    outcomes: Vec<(String, String)>,
    system_out: String,
}

/// Parse a JUnit report independently of the rig's own reader.
fn junit(path: &Path) -> (BTreeMap<String, String>, Vec<Case>) {
    let xml = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut r = quick_xml::Reader::from_str(&xml);
    let (mut suite, mut cases, mut cur, mut in_out) =
        (BTreeMap::new(), Vec::new(), None::<Case>, false);
    let attrs = |e: &quick_xml::events::BytesStart| -> BTreeMap<String, String> {
        e.attributes()
            .map(|a| {
                let a = a.unwrap();
                (
                    String::from_utf8_lossy(a.key.as_ref()).into_owned(),
                    a.unescape_value().unwrap().into_owned(),
                )
            })
            .collect()
    };
    let mut suites = 0;
    loop {
        match r
            .read_event()
            .unwrap_or_else(|e| panic!("{}: invalid XML: {e}\n{xml}", path.display()))
        {
            Event::Start(e) | Event::Empty(e) => {
                let a = attrs(&e);
                match e.name().as_ref() {
                    b"testsuite" => {
                        suites += 1;
                        suite = a;
                    }
                    b"testcase" => {
                        cur = Some(Case {
                            attrs: a,
                            ..Default::default()
                        })
                    }
                    b"property" => {
                        if let Some(c) = &mut cur {
                            c.properties.insert(a["name"].clone(), a["value"].clone());
                        }
                    }
                    b"system-out" => in_out = true,
                    tag @ (b"failure" | b"error" | b"skipped" | b"flakyFailure"
                    | b"rerunFailure") => {
                        if let Some(c) = &mut cur {
                            c.outcomes.push((
                                String::from_utf8_lossy(tag).into_owned(),
                                a.get("message").cloned().unwrap_or_default(),
                            ));
                        }
                    }
                    _ => {}
                }
            }
            Event::Text(t) if in_out => {
                if let Some(c) = &mut cur {
                    c.system_out += &t.unescape().unwrap();
                }
            }
            Event::End(e) => match e.name().as_ref() {
                b"system-out" => in_out = false,
                b"testcase" => cases.extend(cur.take()),
                _ => {}
            },
            Event::Eof => break,
            _ => {}
        }
    }
    assert_eq!(suites, 1, "one testsuite");
    (suite, cases)
}

fn json(path: &Path) -> Value {
    serde_json::from_str(
        &std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display())),
    )
    .unwrap()
}

fn ids(report: &Value) -> Vec<String> {
    report["tests"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t["id"].as_str().unwrap().to_string())
        .collect()
}

/// The shipped suite, in its own modes (in process and lockstep, as CI
/// runs it), passes; the reports say so in a form CI tools read.
#[test]
fn shipped_suite_passes_in_its_ci_modes() {
    let tmp = tempfile::tempdir().unwrap();
    let (xml, rep, out) = (
        tmp.path().join("junit.xml"),
        tmp.path().join("report.json"),
        tmp.path().join("runs"),
    );
    let (st, stdout, stderr) = rig(&[
        "test",
        &s(&shipped_suite()),
        "--retries",
        "1",
        "--junit",
        &s(&xml),
        "--json",
        &s(&rep),
        "--out",
        &s(&out),
    ]);
    let files: Vec<PathBuf> = std::fs::read_dir(shipped_suite())
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    assert!(files.len() >= 12, "{files:?}");
    let r = json(&rep);
    assert_eq!(r["counts"]["total"], files.len(), "{r:#}");
    // The realtime tests carry a timing budget: on a loaded machine (CI)
    // they may be INVALID, which says the machine did not give the timing
    // the test assumes; they must never FAIL or be INCONCLUSIVE. Every
    // other test passes.
    let tests = r["tests"].as_array().unwrap();
    let realtime: Vec<&str> = tests
        .iter()
        .filter(|t| t["mode"] == "realtime")
        .map(|t| t["status"].as_str().unwrap())
        .collect();
    assert_eq!(realtime.len(), 2, "{r:#}");
    assert!(
        realtime
            .iter()
            .all(|s| matches!(*s, "pass" | "flaky" | "invalid")),
        "{stdout}"
    );
    let invalid = realtime.iter().filter(|s| **s == "invalid").count();
    assert_eq!(
        st.success(),
        invalid == 0,
        "rig test rigs/hil: {st}\n{stdout}\n{stderr}"
    );
    for t in tests.iter().filter(|t| t["mode"] != "realtime") {
        assert_eq!(t["status"], "pass", "{t:#}");
    }
    let modes: Vec<&str> = tests.iter().map(|t| t["mode"].as_str().unwrap()).collect();
    assert!(
        modes.contains(&"inprocess") && modes.contains(&"lockstep"),
        "{modes:?}"
    );
    assert!(
        stdout.contains(&format!("{} tests: ", files.len()))
            && stdout.contains(" 0 failed, 0 errors, 0 skipped,"),
        "{stdout}"
    );

    let (suite, cases) = junit(&xml);
    assert_eq!(suite["tests"], files.len().to_string());
    assert_eq!(suite["failures"], "0");
    assert_eq!(suite["errors"], invalid.to_string());
    assert_eq!(cases.len(), files.len());
    for c in &cases {
        // An INVALID realtime test is an <error type="invalid"> naming the broken budget.
        assert!(
            c.outcomes.is_empty()
                || c.outcomes.iter().all(|(k, m)| {
                    matches!(k.as_str(), "error" | "flakyFailure" | "rerunFailure")
                        && m.contains("INVALID")
                }),
            "{c:?}"
        );
        assert!(
            c.attrs["file"].ends_with(".toml") && c.attrs["time"].parse::<f64>().is_ok(),
            "{c:?}"
        );
        // The metrics as properties, the run folder in system-out.
        assert!(
            c.properties.contains_key("metrics.accel_p2p_first_mps2"),
            "{c:?}"
        );
        // The last one named (a retried test's tries each name theirs).
        let dir = c
            .system_out
            .rsplit("run folder: ")
            .next()
            .filter(|_| c.system_out.contains("run folder: "))
            .and_then(|r| r.lines().next())
            .expect("run folder in system-out");
        assert!(
            Path::new(dir).join("summary.json").is_file()
                && Path::new(dir).join("trace.rrd").is_file(),
            "{dir}"
        );
    }
    // The fault-injection test saw the kill and the fail-safe.
    let kill = cases
        .iter()
        .find(|c| c.attrs["name"] == "controller-killed-failsafe")
        .expect("kill test");
    assert!(
        kill.system_out
            .contains("PASS faults == [\"killed\", \"died\", \"failsafe\"]"),
        "{}",
        kill.system_out
    );
    // Lockstep over IPC matches the golden recorded in process, bit for bit.
    let golden = shipped_suite().join("golden-tip-in-none.toml");
    let (st, stdout, stderr) = rig(&[
        "test",
        &s(&golden),
        "--mode",
        "lockstep",
        "--out",
        &s(&tmp.path().join("golden-lockstep")),
    ]);
    assert!(st.success(), "{stdout}\n{stderr}");
    assert!(stdout.contains("1 tests: 1 passed"), "{stdout}");
    // In process the timing bounds are not applicable, and said so.
    let gs = cases
        .iter()
        .find(|c| c.attrs["name"] == "tip-in-gain-scheduled")
        .unwrap();
    assert!(
        gs.system_out
            .contains("SKIP timing.plant.deadline_misses <= 10"),
        "{}",
        gs.system_out
    );
}

/// Failed bounds: exit 1, and the table, the JSON and the JUnit failure
/// name the expectation, the measured value and the bound. A bound on a
/// null metric fails with a message, it does not crash.
#[test]
fn failed_expectations_exit_1_with_measured_values() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("suite");
    std::fs::create_dir(&dir).unwrap();
    scenario(
        &dir,
        "a-passes",
        "gain-scheduled-capped",
        "[expect]\naccel_p2p_first_mps2 = \"< 0.2\"\nfaults = []",
    );
    scenario(
        &dir,
        "b-too-strict",
        "none",
        "[expect]\naccel_p2p_first_mps2 = \"< 0.01\"\n\"trace.samples\" = \">= 3000\"",
    );
    // No torque step: nothing to measure, the drivability metrics are null.
    std::fs::write(
        dir.join("c-null-metric.toml"),
        "name = \"c\"\n[drive]\ngear = 2\nduration_s = 2.0\nengine_torque = [[0.0, 10.0]]\n[test]\nmode = \"inprocess\"\n\
         [expect]\nshuffle_damping = \"> 0.1\"\n",
    )
    .unwrap();
    std::fs::write(
        dir.join("not-a-test.toml"),
        "name = \"x\"\n[drive]\ngear = 2\nduration_s = 1.0\nengine_torque = [[0.0, 10.0]]\n",
    )
    .unwrap();
    let (xml, rep) = (tmp.path().join("j.xml"), tmp.path().join("r.json"));
    let (st, stdout, stderr) = rig(&[
        "test",
        &s(&dir),
        "--junit",
        &s(&xml),
        "--json",
        &s(&rep),
        "--out",
        &s(&tmp.path().join("runs")),
        "-j",
        "2",
    ]);
    assert_eq!(st.code(), Some(1), "{stdout}\n{stderr}");
    assert!(
        stdout.contains("3 tests: 1 passed, 0 flaky, 2 failed"),
        "{stdout}"
    );
    assert!(
        stdout.contains("metrics.accel_p2p_first_mps2 < 0.01: measured 0."),
        "{stdout}"
    );
    assert!(
        stdout.contains(
            "metrics.shuffle_damping > 0.1: measured null (metrics.shuffle_damping is null"
        ),
        "{stdout}"
    );

    let r = json(&rep);
    assert_eq!(
        ids(&r)
            .iter()
            .map(|i| i.rsplit('/').next().unwrap())
            .collect::<Vec<_>>(),
        ["a-passes.toml", "b-too-strict.toml", "c-null-metric.toml"]
    );
    let b = &r["tests"][1];
    assert_eq!(b["status"], "fail");
    let check = b["checks"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["expectation"] == "metrics.accel_p2p_first_mps2 < 0.01")
        .unwrap();
    assert!(check["measured"].as_f64().unwrap() > 0.3, "{check}");
    assert_eq!(check["status"], "fail");
    let samples = b["checks"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["expectation"] == "trace.samples >= 3000")
        .unwrap();
    assert_eq!(
        (samples["status"].as_str(), samples["measured"].as_u64()),
        (Some("pass"), Some(3000))
    );

    let (suite, cases) = junit(&xml);
    assert_eq!(
        (suite["tests"].as_str(), suite["failures"].as_str()),
        ("3", "2")
    );
    let (kind, message) = &cases[1].outcomes[0];
    assert_eq!(kind, "failure");
    assert!(
        message.starts_with("metrics.accel_p2p_first_mps2 < 0.01: measured 0."),
        "{message}"
    );
    assert!(cases[2].outcomes[0].1.contains("is null"), "{:?}", cases[2]);
    assert!(cases[0].outcomes.is_empty());
    // Each test kept its run folder.
    for t in r["tests"].as_array().unwrap() {
        assert!(
            Path::new(t["run_dir"].as_str().unwrap())
                .join("summary.json")
                .is_file(),
            "{t}"
        );
    }
}

/// Bad expectations are bad input: one line naming the file and the key,
/// exit 2, before anything runs (no run folder).
#[test]
fn bad_expectations_are_exit_2_before_anything_runs() {
    let tmp = tempfile::tempdir().unwrap();
    let cases = [
        (
            "unknown-key",
            "",
            "accel_p2p_frist_mps2 = \"< 0.2\"",
            "expect.accel_p2p_frist_mps2",
            "did you mean metrics.accel_p2p_first_mps2",
        ),
        (
            "unknown-path",
            "",
            "\"timing.plant.misses\" = \"<= 10\"",
            "expect.timing.plant.misses",
            "unknown key",
        ),
        (
            "malformed",
            "",
            "clutch_work_j = \"<< 3\"",
            "expect.clutch_work_j",
            "malformed bound",
        ),
        (
            "no-golden",
            "",
            "golden = \"golden/missing.rrd\"",
            "expect.golden",
            "no such file",
        ),
        (
            "bad-mode",
            "mode = \"fast\"",
            "faults = []",
            "test.mode",
            "expected realtime",
        ),
    ];
    for (name, test, expect, key, reason) in cases {
        let dir = tmp.path().join(name);
        std::fs::create_dir(&dir).unwrap();
        // A good test next to the bad one: nothing runs at all.
        scenario(&dir, "good", "linear", "[expect]\nfaults = []");
        let p = dir.join("bad.toml");
        let text = format!("[drive]\ngear = 2\nduration_s = 3.0\nengine_torque = [[1.0, 10.0], [1.1, 90.0]]\n[test]\n{test}\n[expect]\n{expect}\n");
        std::fs::write(&p, text).unwrap();
        let out = tmp.path().join(format!("runs-{name}"));
        let (st, stdout, stderr) = rig(&["test", &s(&dir), "--out", &s(&out)]);
        assert_eq!(st.code(), Some(2), "{name}: {stdout}\n{stderr}");
        assert_eq!(
            stderr.trim().lines().count(),
            1,
            "{name}: one line: {stderr}"
        );
        assert!(
            stderr.contains(&s(&p)) && stderr.contains(key) && stderr.contains(reason),
            "{name}: {stderr}"
        );
        assert!(!out.exists(), "{name}: nothing may run");
        assert!(stdout.is_empty(), "{name}: {stdout}");
        if name == "unknown-key" {
            // `rig run` rejects the same file the same way.
            let (st, _, stderr) = rig(&[
                "run",
                &s(&p),
                "--mode",
                "inprocess",
                "--out",
                &s(&tmp.path().join("run")),
            ]);
            assert_eq!(st.code(), Some(2), "{stderr}");
            assert!(stderr.contains(key), "{stderr}");
        }
    }
    // A folder without any test, a bad partition, an explicit non-test file.
    let empty = tmp.path().join("empty");
    std::fs::create_dir(&empty).unwrap();
    for args in [
        vec!["test".to_string(), s(&empty)],
        vec![
            "test".into(),
            s(&shipped_suite()),
            "--partition".into(),
            "4/3".into(),
        ],
    ] {
        let (st, _, stderr) = rig(&args.iter().map(String::as_str).collect::<Vec<_>>());
        assert_eq!(st.code(), Some(2), "{args:?}: {stderr}");
        assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
    }
}

/// `--partition K/N` slices are disjoint and cover the suite, the same on
/// every machine; `rig test merge` joins their JSON and JUnit reports.
#[test]
fn partitions_cover_the_suite_and_merge_back() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("suite");
    std::fs::create_dir_all(dir.join("sub")).unwrap();
    for (i, c) in ["gain-scheduled", "linear", "rule-based", "pulse", "none"]
        .iter()
        .enumerate()
    {
        let bound = if *c == "none" { "> 0.3" } else { "< 0.7" };
        let d = if i % 2 == 0 {
            dir.clone()
        } else {
            dir.join("sub")
        };
        scenario(
            &d,
            &format!("t{i}-{c}"),
            c,
            &format!("[expect]\naccel_p2p_first_mps2 = \"{bound}\""),
        );
    }
    // One failing test, so the merged result must fail too.
    scenario(
        &dir,
        "t9-fails",
        "none",
        "[expect]\naccel_p2p_first_mps2 = \"< 0.1\"",
    );
    let (st, all, _) = rig(&["test", &s(&dir), "--list"]);
    assert!(st.success());
    let all: Vec<&str> = all.lines().collect();
    assert_eq!(all.len(), 6, "{all:?}");
    let mut seen: Vec<String> = Vec::new();
    let (mut jsons, mut xmls) = (Vec::new(), Vec::new());
    for k in 1..=3 {
        let part = format!("{k}/3");
        let (st, list, _) = rig(&["test", &s(&dir), "--list", "--partition", &part]);
        assert!(st.success());
        let (j, x) = (
            tmp.path().join(format!("p{k}.json")),
            tmp.path().join(format!("p{k}.xml")),
        );
        let (st, stdout, stderr) = rig(&[
            "test",
            &s(&dir),
            "--partition",
            &part,
            "--json",
            &s(&j),
            "--junit",
            &s(&x),
            "--out",
            &s(&tmp.path().join(format!("runs{k}"))),
        ]);
        let r = json(&j);
        assert_eq!(r["partition"], serde_json::json!({"k": k, "n": 3}));
        assert_eq!(r["suite_size"], 6);
        let got = ids(&r);
        // Slice k is every 3rd test of the sorted suite, from the k-th on.
        let want: Vec<String> = all
            .iter()
            .skip(k - 1)
            .step_by(3)
            .map(|l| l.split_whitespace().last().unwrap().to_string())
            .collect();
        assert_eq!(got, want, "{stdout}");
        assert_eq!(list.lines().count(), want.len());
        assert_eq!(
            st.code(),
            Some(if got.iter().any(|i| i.contains("t9-fails")) {
                1
            } else {
                0
            }),
            "{stdout}\n{stderr}"
        );
        seen.extend(got);
        jsons.push(s(&j));
        xmls.push(s(&x));
    }
    let mut sorted = seen.clone();
    sorted.sort();
    sorted.dedup();
    assert_eq!(sorted.len(), seen.len(), "disjoint: {seen:?}");
    assert_eq!(sorted.len(), 6, "covering");

    // Merge the JSON reports (JSON and JUnit out), then the JUnit reports.
    let (mj, mx) = (
        tmp.path().join("merged.json"),
        tmp.path().join("merged.xml"),
    );
    let mut args = vec!["test", "merge"];
    args.extend(jsons.iter().map(String::as_str));
    args.extend([
        "--json",
        mj.to_str().unwrap(),
        "--junit",
        mx.to_str().unwrap(),
    ]);
    let (st, stdout, stderr) = rig(&args);
    assert_eq!(st.code(), Some(1), "one test failed: {stdout}\n{stderr}");
    assert!(stderr.is_empty(), "all partitions present: {stderr}");
    let m = json(&mj);
    assert_eq!(m["counts"]["total"], 6);
    assert_eq!(
        (
            m["counts"]["passed"].as_u64(),
            m["counts"]["failed"].as_u64()
        ),
        (Some(5), Some(1))
    );
    assert_eq!(m["merged_partitions"].as_array().unwrap().len(), 3);
    let mut merged_ids = ids(&m);
    assert!(
        merged_ids.windows(2).all(|w| w[0] < w[1]),
        "suite order: {merged_ids:?}"
    );
    merged_ids.sort();
    assert_eq!(merged_ids, sorted);
    let (suite, cases) = junit(&mx);
    assert_eq!(
        (suite["tests"].as_str(), suite["failures"].as_str()),
        ("6", "1")
    );
    assert_eq!(cases.len(), 6);

    let mx2 = tmp.path().join("merged-from-junit.xml");
    let mut args = vec!["test", "merge"];
    args.extend(xmls.iter().map(String::as_str));
    args.extend(["--junit", mx2.to_str().unwrap()]);
    let (st, stdout, stderr) = rig(&args);
    assert_eq!(st.code(), Some(1), "{stdout}\n{stderr}");
    let (suite2, cases2) = junit(&mx2);
    assert_eq!(
        (suite2["tests"].as_str(), suite2["failures"].as_str()),
        ("6", "1")
    );
    let names = |c: &[Case]| {
        c.iter()
            .map(|c| c.attrs["file"].clone())
            .collect::<Vec<_>>()
    };
    assert_eq!(names(&cases2), names(&cases));
    for (a, b) in cases.iter().zip(&cases2) {
        assert_eq!(a.properties, b.properties);
        assert_eq!(a.outcomes, b.outcomes);
    }

    // A missing partition is reported; the same partition twice is bad input.
    let (st, _, stderr) = rig(&["test", "merge", &jsons[0], &jsons[1]]);
    assert!(
        stderr.contains("partitions missing from the merge: 3/3"),
        "{stderr}"
    );
    let fails = |j: &str| json(Path::new(j))["counts"]["failed"].as_u64().unwrap() > 0;
    assert_eq!(
        st.code(),
        Some(if fails(&jsons[0]) || fails(&jsons[1]) {
            1
        } else {
            0
        })
    );
    let (st, _, stderr) = rig(&["test", "merge", &jsons[0], &jsons[0]]);
    assert_eq!(st.code(), Some(2), "{stderr}");
    assert!(stderr.contains("overlapping"), "{stderr}");
}

/// `--retries N` re-runs a failed realtime test (each try keeps its run
/// folder); `--mode` overrides the test's own mode.
#[test]
fn retries_rerun_a_failed_realtime_test() {
    let tmp = tempfile::tempdir().unwrap();
    let p = tmp.path().join("rt.toml");
    std::fs::write(
        &p,
        // A timing budget nothing breaks: the test is about retrying a FAIL
        // (a broken budget would make the run INVALID instead).
        "name = \"rt\"\n[drive]\ngear = 2\nduration_s = 0.5\nengine_torque = [[0.0, 10.0]]\n[test]\nmode = \"inprocess\"\n\
         [test.timing]\nmax_miss_ratio = 1.0\nmax_stall_ms = 1e6\nmax_link_age_ms = 1e6\nmax_wake_late_us = 1e9\n\
         [expect]\n\"trace.samples\" = \"> 1000000\"\n",
    )
    .unwrap();
    let (xml, rep, out) = (
        tmp.path().join("j.xml"),
        tmp.path().join("r.json"),
        tmp.path().join("runs"),
    );
    let (st, stdout, stderr) = rig(&[
        "test",
        &s(&p),
        "--mode",
        "realtime",
        "--retries",
        "2",
        "--junit",
        &s(&xml),
        "--json",
        &s(&rep),
        "--out",
        &s(&out),
    ]);
    assert_eq!(st.code(), Some(1), "{stdout}\n{stderr}");
    let r = json(&rep);
    let t = &r["tests"][0];
    assert_eq!(
        (t["status"].as_str(), t["mode"].as_str()),
        (Some("fail"), Some("realtime")),
        "{t:#}"
    );
    let attempts = t["attempts"].as_array().unwrap();
    assert_eq!(attempts.len(), 3, "{t:#}");
    for a in attempts {
        assert_eq!(a["status"], "fail");
        assert!(
            Path::new(a["run_dir"].as_str().unwrap())
                .join("summary.json")
                .is_file(),
            "{a}"
        );
    }
    assert!(stdout.contains("(3 tries)"), "{stdout}");
    let (_, cases) = junit(&xml);
    let kinds: Vec<&str> = cases[0].outcomes.iter().map(|(k, _)| k.as_str()).collect();
    assert_eq!(kinds, ["failure", "rerunFailure", "rerunFailure"]);
    // Deterministic modes are not retried: the same run gives the same result.
    let (st, _, _) = rig(&[
        "test",
        &s(&p),
        "--retries",
        "2",
        "--json",
        &s(&rep),
        "--out",
        &s(&tmp.path().join("runs2")),
    ]);
    assert_eq!(st.code(), Some(1));
    assert_eq!(
        json(&rep)["tests"][0]["attempts"].as_array().unwrap().len(),
        1
    );
}

/// A golden recording: `--update-golden` writes it, the same scenario then
/// matches it, and a changed parameter is caught signal by signal.
#[test]
fn golden_trace_is_written_matched_and_catches_a_change() {
    let tmp = tempfile::tempdir().unwrap();
    let p = scenario(
        tmp.path(),
        "g",
        "gain-scheduled",
        "[expect]\ngolden = { path = \"golden/g.rrd\", rel_tol = 1e-9 }",
    );
    let golden = tmp.path().join("golden/g.rrd");
    let out = |n: &str| s(&tmp.path().join(n));
    let (st, _, stderr) = rig(&["test", &s(&p), "--out", &out("r0")]);
    assert_eq!(st.code(), Some(2), "missing golden is bad input: {stderr}");
    let (st, stdout, stderr) = rig(&["test", &s(&p), "--update-golden", "--out", &out("r1")]);
    assert!(st.success() && golden.is_file(), "{stdout}\n{stderr}");
    let (st, stdout, _) = rig(&["test", &s(&p), "--out", &out("r2")]);
    assert!(st.success(), "{stdout}");
    let (st, stdout, _) = rig(&[
        "test",
        &s(&p),
        "--set",
        "vehicle.mass_kg=1500",
        "--out",
        &out("r3"),
    ]);
    assert_eq!(st.code(), Some(1), "{stdout}");
    assert!(
        stdout.contains("trace.rrd == golden golden/g.rrd")
            && stdout.contains("series differ")
            && stdout.contains("max |Δ|"),
        "{stdout}"
    );
}
