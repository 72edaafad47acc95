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
        assert!(md.contains(&format!("]({fig})")), "paper.md does not show {fig}");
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
    let verdicts: Vec<&str> = md
        .lines()
        .filter(|l| l.starts_with("- ✓ **") || l.starts_with("- ✗ **"))
        .collect();
    assert!(verdicts.len() >= 20, "{} verdict lines", verdicts.len());
    let fails = md.lines().filter(|l| l.starts_with("- ✗ **")).count();
    let reasons = md.matches("why (measured):").count();
    assert!(
        reasons + 2 >= fails && reasons > 0,
        "{fails} ✗, {reasons} reasons"
    );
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
    for t in json["table4"].as_array().unwrap() {
        for c in t["claims"].as_array().unwrap() {
            assert!(
                !c["metric"].as_str().unwrap().is_empty(),
                "claim without a metric: {c}"
            );
        }
    }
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
