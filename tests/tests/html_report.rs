//! `rig test --html`: one self-contained page whose numbers are the JSON
//! report's, with a figure for every failing test, rendered by headless
//! Chromium (in a network namespace with nothing but loopback).

use std::collections::BTreeMap;
use std::path::Path;

use clutch_hil_tests::{coloured_pixels, repo, rig_within, LoopbackOnly};
use serde_json::Value;

/// `name="value"` attributes of every element whose tag starts with `open`
/// (e.g. `<tr data-test`).
fn elements(html: &str, open: &str) -> Vec<BTreeMap<String, String>> {
    html.match_indices(open)
        .map(|(i, _)| {
            let tag = &html[i..i + html[i..].find('>').unwrap()];
            let mut attrs = BTreeMap::new();
            let mut rest = tag;
            while let Some(eq) = rest.find("=\"") {
                let name = rest[..eq].rsplit(' ').next().unwrap().to_string();
                let after = &rest[eq + 2..];
                let end = after.find('"').unwrap();
                attrs.insert(
                    name,
                    after[..end]
                        .replace("&quot;", "\"")
                        .replace("&lt;", "<")
                        .replace("&gt;", ">")
                        .replace("&amp;", "&"),
                );
                rest = &after[end + 1..];
            }
            attrs
        })
        .collect()
}

fn write_suite(dir: &Path) {
    let req = std::fs::read_to_string(repo().join("rigs/hil/tip-in-requirements.toml")).unwrap();
    std::fs::write(dir.join("requirements.toml"), &req).unwrap();
    // The same requirements with the damping bound tightened past what the controller does.
    let tight = req
        .replace("name = \"tip-in-requirements\"", "name = \"tight\"")
        .replace("< 0.1 m/s²\"", "< 0.04 m/s²\"");
    assert_ne!(tight, req);
    std::fs::write(dir.join("tight.toml"), tight).unwrap();
    std::fs::write(
        dir.join("metric.toml"),
        "name = \"metric\"\n[drive]\ngear = 2\nduration_s = 10.0\nengine_torque = [[6.0, 10.0], [6.1, 90.0]]\n\
         [controller]\nname = \"linear\"\n[test]\nmode = \"inprocess\"\n[expect]\n\"metrics.accel_p2p_first_mps2\" = \"< 0.1\"\n",
    )
    .unwrap();
}

#[test]
fn the_html_report_holds_the_json_reports_numbers_and_renders() {
    let tmp = tempfile::tempdir().unwrap();
    let suite = tmp.path().join("suite");
    std::fs::create_dir_all(&suite).unwrap();
    write_suite(&suite);
    let (html_path, json_path) = (
        tmp.path().join("report.html"),
        tmp.path().join("report.json"),
    );
    let (code, stdout, stderr) = rig_within(
        &[
            "test",
            &suite.display().to_string(),
            "--out",
            &tmp.path().join("runs").display().to_string(),
            "--html",
            &html_path.display().to_string(),
            "--json",
            &json_path.display().to_string(),
        ],
        std::time::Duration::from_secs(300),
    );
    assert_eq!(code, 1, "two tests fail: {stdout}{stderr}");
    let html = std::fs::read_to_string(&html_path).unwrap();
    let json: Value = serde_json::from_str(&std::fs::read_to_string(&json_path).unwrap()).unwrap();

    // Self-contained: nothing is fetched from anywhere.
    for needle in ["<script", "http://", "https://", "<link", "@import"] {
        assert!(!html.contains(needle), "the page references {needle}");
    }
    // The counts.
    for c in elements(&html, "<b data-count") {
        let key = &c["data-count"];
        let i = html.find(&format!("data-count=\"{key}\">")).unwrap() + key.len() + 14;
        let shown: u64 = html[i..i + html[i..].find('<').unwrap()].parse().unwrap();
        assert_eq!(
            Some(shown),
            json["counts"][key.as_str()].as_u64(),
            "count {key}"
        );
    }
    // Every test: status, duration, worst margin and its check, as in the JSON.
    let rows = elements(&html, "<tr data-test");
    let tests = json["tests"].as_array().unwrap();
    assert_eq!(rows.len(), tests.len());
    for (row, t) in rows.iter().zip(tests) {
        assert_eq!(row["data-test"], t["id"].as_str().unwrap());
        assert_eq!(row["data-status"], t["status"].as_str().unwrap());
        // Both read by the same (JSON) parser: the page writes the JSON's digits.
        let num = |s: &str| serde_json::from_str::<f64>(s).unwrap();
        let dur = num(&row["data-duration-s"]);
        assert_eq!(dur, t["duration_s"].as_f64().unwrap(), "{}", t["id"]);
        match t.get("worst_margin") {
            Some(w) => {
                let (m, n) = (num(&row["data-margin"]), num(&row["data-normalised"]));
                assert_eq!(m, w["margin"].as_f64().unwrap());
                assert_eq!(n, w["normalised"].as_f64().unwrap());
                assert!(html.contains(&format!(
                    "<code>{}</code>",
                    w["check"]
                        .as_str()
                        .unwrap()
                        .replace('<', "&lt;")
                        .replace('>', "&gt;")
                )));
            }
            None => assert!(!row.contains_key("data-margin")),
        }
    }
    let tight = tests
        .iter()
        .find(|t| t["id"].as_str().unwrap().ends_with("tight.toml"))
        .unwrap();
    assert_eq!(tight["status"], "fail");
    assert!(tight["worst_margin"]["margin"].as_f64().unwrap() < 0.0);
    // A figure for each failing test: the signal with its bound, window and
    // decision point; the metric on a number line with its bound.
    let failures = elements(&html, "<div class=\"failure\"");
    assert_eq!(failures.len(), 2);
    let section = |id: &str| {
        let i = html.find(&format!("data-test=\"{id}\"><h3>")).unwrap();
        &html[i..i + html[i..].find("</div>\n").unwrap()]
    };
    let fig = section(tight["id"].as_str().unwrap());
    for class in ["signal", "bound", "window", "decision"] {
        assert!(
            fig.contains(&format!("class=\"{class}\"")),
            "tight.toml figure: {class}"
        );
    }
    assert!(fig.contains("bound 0.04"));
    let metric = tests
        .iter()
        .find(|t| t["id"].as_str().unwrap().ends_with("metric.toml"))
        .unwrap();
    let fig = section(metric["id"].as_str().unwrap());
    assert!(
        fig.contains("class=\"bound\"") && fig.contains("bound 0.1"),
        "{fig}"
    );
    // Links to each run's trace.rrd, relative to the page.
    for t in tests {
        let dir = Path::new(t["run_dir"].as_str().unwrap());
        let rel = dir.strip_prefix(tmp.path()).unwrap().join("trace.rrd");
        assert!(
            html.contains(&format!("href=\"{}\"", rel.display())),
            "{}",
            rel.display()
        );
        assert!(tmp.path().join(&rel).is_file());
    }

    // Headless Chromium renders it: the page is not blank, the red of the
    // FAIL badges and bounds and the blue of the curves are on it.
    let ns = LoopbackOnly::new("rep");
    let shot = tmp.path().join("report.png");
    let st = ns
        .command(&repo().join("scripts/chromium-screenshot.sh"))
        .arg(format!("file://{}", html_path.display()))
        .arg(&shot)
        .args(["1400x1400", "30"])
        .status()
        .unwrap();
    assert!(st.success(), "chromium-screenshot.sh failed");
    if let Ok(dir) = std::env::var("CLUTCH_HIL_KEEP_SCREENSHOT") {
        let _ = std::fs::copy(&shot, Path::new(&dir).join("report.png"));
    }
    let coloured = coloured_pixels(&shot, (0, 0, 1400, 1400), 1, 2);
    assert!(
        coloured[0] > 500 && coloured[1] > 500,
        "rendered with colour in both halves: {coloured:?}"
    );
}
