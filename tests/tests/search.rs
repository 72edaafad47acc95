//! `rig search` end to end (issue 21): the real binary finds and shrinks a
//! failure, writes it as a scenario file that `rig test` fails, confirms it
//! in lockstep on the real processes with metrics equal to the in-process
//! search's bit for bit, and `rig replay` reproduces that run bit for bit;
//! `--boundary` writes the map and the numbers; bad input is exit 2;
//! `rig search merge` joins partitions.
//!
//! Build the binaries first: `cargo build --release --workspace --bins`.

use std::path::Path;
use std::time::Duration;

use clutch_hil_tests::rig_within;
use serde_json::Value;

const DELAY: &str = "links.controller_actuator.delay_ms";

/// `rig search` explores many runs: a longer timeout than one run.
fn rig(args: &[&str]) -> (i32, String, String) {
    rig_within(args, Duration::from_secs(600))
}

/// A 7.5 s tip-in with the linear controller that holds its first
/// peak-to-peak bound without delay and loses it with enough command delay.
fn scenario(dir: &Path) -> String {
    let path = dir.join("delayed.toml");
    std::fs::write(
        &path,
        format!(
            r#"name = "delayed"
[drive]
gear = 2
duration_s = 7.5
engine_torque = [[6.0, 10.0], [6.1, 90.0]]
[controller]
name = "linear"
[expect]
faults = []
accel_p2p_first_mps2 = "< 0.6"
[search]
seed = 1
"{DELAY}" = "0..20 step 0.5"
"links.sensors_controller.jitter_ms" = "0..4 step 0.25"
"#
        ),
    )
    .unwrap();
    path.display().to_string()
}

fn json(path: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

#[test]
fn a_found_failure_becomes_a_regression_case_that_fails_and_replays_bit_for_bit() {
    let dir = tempfile::tempdir().unwrap();
    let file = scenario(dir.path());
    let out = dir.path().join("search");
    let (code, stdout, stderr) = rig(&[
        "search",
        &file,
        "--budget",
        "32",
        "--out",
        &out.display().to_string(),
    ]);
    assert_eq!(code, 1, "a failure was found: exit 1\n{stdout}\n{stderr}");
    assert!(stdout.contains("smallest failing case"), "{stdout}");
    let report = json(&out.join("search.json"));
    assert_eq!(report["format"], "clutch-hil search 1");
    assert_eq!(report["tried"].as_array().unwrap().len(), 32);
    let shrunk = &report["shrunk"]["point"]["values"];
    assert_eq!(
        shrunk.as_array().unwrap().len(),
        1,
        "one knob suffices: {shrunk}"
    );

    // Confirmed in lockstep: fails there too, metrics bit for bit.
    let c = &report["confirmations"][0];
    assert_eq!(c["mode"], "lockstep", "{c}");
    assert_eq!(c["failed"], true, "{c}");
    assert_eq!(c["metrics_equal_inprocess"], true, "{c}");

    // The case file fails under `rig test`.
    let case = out.join("case.toml");
    let text = std::fs::read_to_string(&case).unwrap();
    assert!(
        !text.contains("[search]") && text.contains(DELAY.rsplit('.').next().unwrap()),
        "{text}"
    );
    let (code, stdout, stderr) = rig(&[
        "test",
        &case.display().to_string(),
        "--out",
        &dir.path().join("test").display().to_string(),
    ]);
    assert_eq!(code, 1, "rig test fails the case\n{stdout}\n{stderr}");

    // The lockstep confirmation run replays bit for bit.
    let run_dir = c["run_dir"].as_str().unwrap();
    let replay = dir.path().join("replay");
    let (code, stdout, stderr) = rig(&["replay", run_dir, "--out", &replay.display().to_string()]);
    assert_eq!(code, 0, "{stdout}\n{stderr}");
    let r = json(&replay.join("replay.json"));
    assert_eq!(r["bit_exact"], true, "{r}");
}

#[test]
fn a_boundary_study_writes_the_map_and_the_numbers() {
    let dir = tempfile::tempdir().unwrap();
    let file = scenario(dir.path());
    let out = dir.path().join("boundary");
    let (code, stdout, stderr) = rig(&[
        "search",
        &file,
        "--boundary",
        &format!("{DELAY},links.sensors_controller.jitter_ms"),
        "--confirm",
        "none",
        "--out",
        &out.display().to_string(),
    ]);
    assert_eq!(code, 0, "{stdout}\n{stderr}");
    let png = std::fs::metadata(out.join("boundary.png")).unwrap();
    assert!(png.len() > 10_000, "a real figure: {} bytes", png.len());
    let b = &json(&out.join("search.json"))["boundary"];
    assert_eq!(b["knobs"][0], DELAY);
    assert_eq!(b["cells"].as_array().unwrap().len(), 11 * 11);
    let edges = b["edges"].as_array().unwrap();
    assert_eq!(edges.len(), 11);
    // The jitter the controller tolerates shrinks as the delay grows: at
    // no delay the whole jitter range holds, at the largest it does not.
    let last_pass = |e: &Value| e["last_pass"].as_f64().unwrap_or(-1.0);
    assert!(last_pass(&edges[0]) >= last_pass(&edges[10]), "{edges:?}");
    assert!(edges[10]["first_fail"].is_number(), "{edges:?}");
    assert!(
        stdout.contains("holds up to") || stdout.contains("fails"),
        "{stdout}"
    );
}

#[test]
fn bad_search_input_is_one_line_and_exit_2() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bad.toml");
    std::fs::write(
        &path,
        "[drive]\ngear = 2\nduration_s = 7.0\nengine_torque = [[6.0, 10.0], [6.1, 90.0]]\n[expect]\nfaults = []\n[search]\n\"links.nowhere.delay_ms\" = \"0..5\"\n",
    )
    .unwrap();
    let (code, stdout, stderr) = rig(&["search", &path.display().to_string()]);
    assert_eq!(code, 2, "{stdout}\n{stderr}");
    assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
    assert!(
        stderr.contains("bad.toml") && stderr.contains("links.nowhere"),
        "{stderr}"
    );
    let (code, _, stderr) = rig(&[
        "search",
        &scenario(dir.path()),
        "--boundary",
        "links.sensors_controller.seed",
    ]);
    assert_eq!(code, 2, "{stderr}");
}

#[test]
fn partitions_merge_into_the_whole_search() {
    let dir = tempfile::tempdir().unwrap();
    let file = scenario(dir.path());
    let mut parts = Vec::new();
    for k in 1..=2 {
        let out = dir.path().join(format!("p{k}"));
        let (code, stdout, stderr) = rig(&[
            "search",
            &file,
            "--budget",
            "16",
            "--confirm",
            "none",
            "--partition",
            &format!("{k}/2"),
            "--quiet",
            "--out",
            &out.display().to_string(),
        ]);
        assert!(code == 0 || code == 1, "{stdout}\n{stderr}");
        parts.push(out.join("search.json").display().to_string());
    }
    let merged = dir.path().join("merged.json");
    let mut args = vec!["search", "merge"];
    args.extend(parts.iter().map(String::as_str));
    let m = merged.display().to_string();
    args.extend(["--json", &m]);
    let (code, stdout, stderr) = rig(&args);
    assert!(code == 0 || code == 1, "{stdout}\n{stderr}");
    let r = json(&merged);
    assert_eq!(r["merged_partitions"].as_array().unwrap().len(), 2);
    let mut idx: Vec<u64> = r["tried"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t["index"].as_u64().unwrap())
        .collect();
    let n = idx.len();
    idx.dedup();
    assert_eq!(idx.len(), n, "disjoint");
    assert_eq!(n, 16);
    assert!(r.get("note").is_none(), "{r}");
    // The same slice twice is refused.
    let (code, _, stderr) = rig(&["search", "merge", &parts[0], &parts[0]]);
    assert_eq!(code, 2, "{stderr}");
}

/// `rig search bench` (issue 33): every requirement of a folder with each
/// strategy for N seeds, stopping at the first falsification, ARCH-COMP's
/// table as markdown and JSON; partitions merge into the same table; a
/// folder without requirements or an unknown strategy is bad input.
#[test]
fn the_benchmark_table_counts_falsified_runs_per_strategy_and_partitions_merge() {
    let dir = tempfile::tempdir().unwrap();
    let reqs = dir.path().join("reqs");
    std::fs::create_dir(&reqs).unwrap();
    // CL1 fails everywhere (the first candidate falsifies it); CL2 holds
    // everywhere (nothing in the space reaches 100 m/s²).
    for (name, bound) in [("CL1", "< 0.01"), ("CL2", "< 100")] {
        std::fs::write(
            reqs.join(format!("{name}.toml")),
            format!(
                r#"name = "{name}"
description = "{name}: first p2p {bound}"
[drive]
gear = 2
duration_s = 3.0
engine_torque = [[1.0, 10.0], [1.1, 90.0]]
[controller]
name = "linear"
[expect]
accel_p2p_first_mps2 = "{bound}"
[search]
"{DELAY}" = "0..10 step 1"
"#
            ),
        )
        .unwrap();
    }
    let r = reqs.display().to_string();
    let whole = dir.path().join("whole");
    let (code, stdout, stderr) = rig(&[
        "search",
        "bench",
        &r,
        "--runs",
        "2",
        "--budget",
        "12",
        "--out",
        &whole.display().to_string(),
    ]);
    assert_eq!(code, 0, "{stdout}\n{stderr}");
    assert!(
        stdout.contains("| CL1 | random | 2/2 | 1.0 | 1.0 |"),
        "{stdout}"
    );
    assert!(stdout.contains("| CL2 | cmaes | 0/2 | — | — |"), "{stdout}");
    let b = json(&whole.join("bench.json"));
    assert_eq!(
        b["rows"].as_array().unwrap().len(),
        6,
        "2 requirements x 3 strategies"
    );
    assert_eq!(b["runs"].as_array().unwrap().len(), 12);
    for run in b["runs"].as_array().unwrap() {
        let cl2 = run["requirement"] == "CL2";
        assert_eq!(run["falsified"], !cl2, "{run}");
        // CL1: the first candidate; CL2: the whole budget.
        let (first, sims) = (
            &run["simulations_to_first"],
            run["simulations"].as_u64().unwrap(),
        );
        assert!(
            if cl2 {
                first.is_null() && sims == 12
            } else {
                first == 1
            },
            "{run}"
        );
    }
    let md = std::fs::read_to_string(whole.join("bench.md")).unwrap();
    assert!(
        md.contains("| requirement | strategy | falsified |"),
        "{md}"
    );

    // Two slices, merged: the same rows.
    let mut parts = Vec::new();
    for k in 1..=2 {
        let out = dir.path().join(format!("p{k}"));
        let (code, stdout, stderr) = rig(&[
            "search",
            "bench",
            &r,
            "--runs",
            "2",
            "--budget",
            "12",
            "--quiet",
            "--partition",
            &format!("{k}/2"),
            "--out",
            &out.display().to_string(),
        ]);
        assert_eq!(code, 0, "{stdout}\n{stderr}");
        parts.push(out.join("bench.json").display().to_string());
    }
    let merged = dir.path().join("merged");
    let m = merged.display().to_string();
    let (code, stdout, stderr) = rig(&[
        "search", "bench", "merge", &parts[0], &parts[1], "--out", &m,
    ]);
    assert_eq!(code, 0, "{stdout}\n{stderr}");
    let rows = |v: &Value| {
        v["rows"]
            .as_array()
            .unwrap()
            .iter()
            .map(|r| {
                (
                    r["requirement"].clone(),
                    r["strategy"].clone(),
                    r["falsified"].clone(),
                    r["median_simulations"].clone(),
                )
            })
            .collect::<Vec<_>>()
    };
    assert_eq!(rows(&json(&merged.join("bench.json"))), rows(&b));

    let empty = dir.path().join("empty");
    std::fs::create_dir(&empty).unwrap();
    let (code, _, stderr) = rig(&["search", "bench", &empty.display().to_string()]);
    assert_eq!(code, 2, "{stderr}");
    assert!(stderr.contains("no requirement files"), "{stderr}");
    let (code, _, stderr) = rig(&["search", "bench", &r, "--strategies", "annealing"]);
    assert_eq!(code, 2, "{stderr}");
}
