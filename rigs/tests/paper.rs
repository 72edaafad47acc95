//! `rig paper` in-process (issue 19): the report has Table 4 side by side,
//! the figures it names, every claim with a verdict and its metric, the
//! studies; paper.json says the same.

use std::process::Command;

#[test]
fn rig_paper_writes_the_report_with_table_claims_and_figures() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("paper");
    let t = std::time::Instant::now();
    let run = Command::new(env!("CARGO_BIN_EXE_rig"))
        .args(["paper", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&run.stdout);
    println!("{stdout}{}", String::from_utf8_lossy(&run.stderr));
    println!("rig paper took {:.1} s", t.elapsed().as_secs_f64());
    assert!(run.status.success());
    let md = std::fs::read_to_string(out.join("paper.md")).unwrap();
    // Table 4 side by side: the paper's ratings next to the measured figures, on both ECUs.
    for needle in [
        "## Table 4, side by side",
        "### paper ECU (`controller.ecu=paper`)",
        "### rig ECU (`controller.ecu=rig`)",
        "| rule-based | Moderate |",
        "| pulse | Poor |",
        "| Very good |",
        "| gain-scheduled | Good |",
    ] {
        assert!(md.contains(needle), "paper.md lacks {needle:?}");
    }
    // The figures in the paper's layout, each written and referenced.
    for fig in [
        "fig14-rule-based.png",
        "fig15-pulse.png",
        "fig19-linear.png",
        "fig22-gain-scheduled.png",
        "fig20-k-sweep.png",
        "fig20-trend.png",
    ] {
        assert!(
            md.contains(&format!("]({fig})")),
            "paper.md does not show {fig}"
        );
        let len = std::fs::metadata(out.join(fig)).unwrap().len();
        assert!(len > 10_000, "{fig}: {len} bytes");
    }
    // Every claim: a verdict, its metric; every ✗ with a measured reason.
    for needle in [
        "damps the shuffle",
        "best acceleration response",
        "Table 4 'Clutch wear' column",
        "Table 4 'Performance' column",
        "larger K gives more overshoot",
        "about halves",
        "stable for any K > 0",
    ] {
        assert!(md.contains(needle), "paper.md lacks the claim {needle:?}");
    }
    let lines: Vec<&str> = md.lines().collect();
    let verdicts: Vec<usize> = (0..lines.len())
        .filter(|&i| lines[i].starts_with("- ✓ **") || lines[i].starts_with("- ✗ **"))
        .collect();
    // 9 claims on 2 ECUs, and eq. 50's stability on the paper's.
    assert_eq!(verdicts.len(), 19, "verdict lines");
    for &i in &verdicts {
        if lines[i].starts_with("- ✗ **") {
            assert!(
                lines
                    .get(i + 1)
                    .is_some_and(|l| l.starts_with("  - why (measured): ")),
                "a ✗ without its measured reason: {}",
                lines[i]
            );
        }
    }
    // The ✗ of the default scenario come with the findings, re-measured.
    for needle in [
        "not the pulsing: with N′ = 0 pulse still does",
        "no K in it",
        "the trend depends on the initial speed",
        "`none` settles sooner",
    ] {
        assert!(md.contains(needle), "paper.md lacks the finding {needle:?}");
    }
    // The studies, re-measured.
    for needle in [
        "The rig's additions and their share",
        "Eq. 36's friction coefficient × K",
        "The initial speed",
        "Sampled stability bound and measured chatter",
        "On the simplified model",
    ] {
        assert!(md.contains(needle), "paper.md lacks {needle:?}");
    }
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("paper.json")).unwrap()).unwrap();
    let tables = json["table4"].as_array().unwrap();
    assert_eq!(tables.len(), 2, "both ECUs");
    for t in tables {
        for c in t["claims"].as_array().unwrap() {
            assert!(
                !c["metric"].as_str().unwrap().is_empty(),
                "claim without a metric: {c}"
            );
            assert!(c["holds"].is_boolean(), "every claim evaluated: {c}");
        }
        assert_eq!(t["controllers"].as_array().unwrap().len(), 5);
    }
    assert!(
        json["table4_inprocess"].is_null(),
        "in-process: one table set"
    );
    assert_eq!(json["speeds"].as_array().unwrap().len(), 8);
    assert_eq!(json["mu_k"].as_array().unwrap().len(), 16);
    assert_eq!(json["stability"].as_array().unwrap().len(), 2);
    assert!(json["stability_claim"]["metric"].as_str().is_some());
}

/// `--mode lockstep`: Table 4 on the real processes too, and the section
/// that compares them with in-process (lockstep is bit-identical to it, so
/// nothing differs).
#[test]
fn rig_paper_in_lockstep_shows_where_it_differs_from_inprocess() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("paper");
    let run = Command::new(env!("CARGO_BIN_EXE_rig"))
        .args(["paper", "--mode", "lockstep", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    println!(
        "{}{}",
        String::from_utf8_lossy(&run.stdout),
        String::from_utf8_lossy(&run.stderr)
    );
    assert!(run.status.success());
    let md = std::fs::read_to_string(out.join("paper.md")).unwrap();
    assert!(md.contains("## lockstep against in-process"), "{md}");
    assert!(
        md.contains("0 of 50 figures differ from in-process."),
        "{md}"
    );
    assert!(md.contains("Verdicts that differ from in-process: none."));
    // Each run kept its folder with a summary.
    for ecu in ["runs-paper-ecu", "runs-rig-ecu"] {
        let runs = std::fs::read_dir(out.join(ecu)).unwrap().count();
        assert_eq!(runs, 5, "{ecu}");
    }
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("paper.json")).unwrap()).unwrap();
    assert_eq!(json["mode"], "lockstep");
    assert_eq!(json["table4_inprocess"].as_array().unwrap().len(), 2);
}

#[test]
fn rig_paper_rejects_bad_input_before_running() {
    let dir = tempfile::tempdir().unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_rig"))
        .args(["paper", "--set", "controller.gain=-1", "--out"])
        .arg(dir.path().join("paper"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(err.contains("controller.gain"), "{err}");
    assert!(!dir.path().join("paper").exists(), "nothing ran");
}

#[test]
fn rig_list_names_the_rig_additions() {
    let out = Command::new(env!("CARGO_BIN_EXE_rig"))
        .arg("list")
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("Rig additions"), "{text}");
    for (name, _, _) in controller_rt::RIG_ADDITIONS {
        assert!(text.contains(name), "rig list lacks {name}");
    }
    assert!(text.contains("ecu = \"rig\""), "the ecu option is listed");
}
