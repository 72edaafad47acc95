//! The rig's robustness margins of its signal assessments against an
//! independent STL monitor, rtamt (PyPI, pinned; installed by `.ci/run`).
//! `rig test` runs a scenario in process; its run's `trace.rrd` (the
//! recording the rig assessed) is exported as CSV; then
//! `scripts/stl/rtamt_margins.py` translates every `[[expect.signal]]` to
//! STL and evaluates it with rtamt's discrete-time offline monitor on those
//! samples. Every assessment's margin in the JSON report (`tests[].margins`)
//! must equal rtamt's robustness at the window's start, in the same unit,
//! with the same sign.
//!
//! Tolerance: 1e-9 × max(1, the margin's scale). Both sides evaluate the
//! same samples (the CSV holds every value in its shortest round-trip form
//! and every time to the nanosecond) with the same floating-point steps
//! (`x - c`, `|·|`, `c - q`, min / max): the bounds margins agree bit for
//! bit (to an ulp: the report's numbers pass through serde_json's float
//! parser once). A trigger–response margin is `within` minus the worst delay, the
//! rig's from sample times (`t_s - t_k`, each `ns · 1e-9`), rtamt's from
//! the smallest deadline `d` samples it finds satisfied (`d · 1 ms`); they
//! differ by rounding (~1e-16 s). 1e-9 is far above that and far below what
//! a real disagreement would show: one sample earlier or later (1 ms), or
//! one sample's change of the signal.
//!
//! Without rtamt (or with another version) this test fails, never skips:
//! `scripts/rtamt-python.sh` installs the pinned one in its own venv (`.ci/run`
//! calls it first); `$RTAMT_PYTHON` names another interpreter.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

use clutch_hil_tests::{repo, rig_within, run_binary};
use serde_json::Value;

/// The version `.ci/run` installs.
const RTAMT_VERSION: &str = "0.4.10";

/// The interpreter with rtamt: `$RTAMT_PYTHON`, else the pinned venv's
/// (`scripts/rtamt-python.sh` installs it on first use; `.ci/run` does).
fn python() -> String {
    if let Ok(p) = std::env::var("RTAMT_PYTHON") {
        return p;
    }
    let out = Command::new(repo().join("scripts/rtamt-python.sh"))
        .output()
        .expect("scripts/rtamt-python.sh");
    assert!(
        out.status.success(),
        "scripts/rtamt-python.sh could not install rtamt {RTAMT_VERSION}: {}",
        String::from_utf8_lossy(&out.stderr).trim()
    );
    String::from_utf8_lossy(&out.stdout).trim().to_string()
}

/// Panics, with how to install it, unless the pinned rtamt can be imported.
fn require_rtamt() {
    let py = python();
    let install = format!("scripts/rtamt-python.sh, or {py} -m pip install rtamt=={RTAMT_VERSION}");
    let out = Command::new(&py)
        .args([
            "-c",
            "import importlib.metadata as m, rtamt; print(m.version('rtamt'))",
        ])
        .output()
        .unwrap_or_else(|e| {
            panic!("cannot run {py} for rtamt: {e}; install Python 3 and {install}")
        });
    assert!(
        out.status.success(),
        "rtamt cannot be imported by {py}: {}; install it: {install}",
        String::from_utf8_lossy(&out.stderr).trim()
    );
    let version = String::from_utf8_lossy(&out.stdout).trim().to_string();
    assert_eq!(
        version, RTAMT_VERSION,
        "{py} has rtamt {version}, the check is pinned to {RTAMT_VERSION}: {install}"
    );
}

/// `rig test SCENARIO --mode inprocess`: (exit code, the JSON report, its
/// one test's run folder).
fn rig_test(scenario: &Path, tmp: &Path, tag: &str, sets: &[&str]) -> (i32, Value, PathBuf) {
    let json = tmp.join(format!("{tag}.json"));
    let mut args: Vec<String> = vec![
        "test".into(),
        scenario.display().to_string(),
        "--mode".into(),
        "inprocess".into(),
        "--out".into(),
        tmp.join(format!("runs-{tag}")).display().to_string(),
        "--json".into(),
        json.display().to_string(),
    ];
    for s in sets {
        args.extend(["--set".to_string(), s.to_string()]);
    }
    let refs: Vec<&str> = args.iter().map(String::as_str).collect();
    let (code, stdout, stderr) = rig_within(&refs, Duration::from_secs(300));
    let text = std::fs::read_to_string(&json)
        .unwrap_or_else(|e| panic!("{}: {e}\n{stdout}{stderr}", json.display()));
    let report: Value = serde_json::from_str(&text).unwrap();
    let tests = report["tests"].as_array().unwrap();
    assert_eq!(tests.len(), 1, "{stdout}");
    let run_dir = PathBuf::from(
        tests[0]["run_dir"]
            .as_str()
            .unwrap_or_else(|| panic!("no run_dir: {stdout}{stderr}")),
    );
    (code, report, run_dir)
}

/// rtamt's side: the run's recording as CSV, then the script's JSON.
fn rtamt_margins(run_dir: &Path, scenario: &Path) -> Value {
    let trace = rig_run::trace::trace_from_rrd(&run_dir.join("trace.rrd"))
        .unwrap_or_else(|e| panic!("{}: {e:#}", run_dir.display()));
    rig_run::export::write_csv(&trace, run_dir).unwrap_or_else(|e| panic!("{e:#}"));
    let script = repo().join("scripts/stl/rtamt_margins.py");
    let args = [
        script.display().to_string(),
        run_dir.display().to_string(),
        scenario.display().to_string(),
    ];
    let refs: Vec<&str> = args.iter().map(String::as_str).collect();
    let (st, stdout, stderr) = run_binary(Path::new(&python()), &refs, Duration::from_secs(600));
    assert!(
        st.success(),
        "{} failed ({st}; 3: rtamt missing): {stderr}",
        script.display()
    );
    serde_json::from_str(&stdout).unwrap_or_else(|e| panic!("{e}: {stdout}"))
}

/// One assessment both ways.
#[derive(Debug)]
struct Pair {
    /// Its place in the scenario file.
    index: u64,
    name: String,
    form: String,
    rig: f64,
    rtamt: f64,
}

/// Every assessment's margin in the report against rtamt's robustness;
/// returns the pairs (printed: `cargo test -- --nocapture`).
fn compare(scenario: &str, sets: &[&str], expected_exit: i32) -> Vec<Pair> {
    require_rtamt();
    let tmp = tempfile::tempdir().unwrap();
    let file = repo().join(scenario);
    let (code, report, run_dir) = rig_test(&file, tmp.path(), "t", sets);
    assert_eq!(code, expected_exit, "{scenario}: {report}");
    let stl = rtamt_margins(&run_dir, &file);
    assert_eq!(stl["rtamt_version"], RTAMT_VERSION, "{stl}");
    let margins = report["tests"][0]["margins"].as_array().unwrap();
    let assessed = stl["assessments"].as_object().unwrap();
    assert!(!assessed.is_empty(), "{stl}");
    let mut pairs = Vec::new();
    for (name, a) in assessed {
        let prefix = format!("{name}: ");
        let rig: Vec<&Value> = margins
            .iter()
            .filter(|m| m["check"].as_str().is_some_and(|c| c.starts_with(&prefix)))
            .collect();
        assert_eq!(
            rig.len(),
            1,
            "{scenario}: {name}: the report's margins: {margins:?}"
        );
        let m = rig[0];
        assert!(
            a["skipped"].is_null(),
            "{scenario}: {name}: not checked by rtamt: {}",
            a["skipped"]
        );
        assert_eq!(m["unit"], a["unit"], "{scenario}: {name}");
        let (rig_margin, scale) = (m["margin"].as_f64().unwrap(), m["scale"].as_f64().unwrap());
        let robustness = a["robustness"]
            .as_f64()
            .unwrap_or_else(|| panic!("{scenario}: {name}: {a}"));
        let tol = 1e-9 * scale.abs().max(1.0);
        assert!(
            (robustness - rig_margin).abs() <= tol,
            "{scenario}: {name}: the rig's margin {rig_margin} {unit}, rtamt's robustness \
             {robustness} (difference {:e}, tolerance {tol:e}); STL: {}",
            robustness - rig_margin,
            a["stl"],
            unit = a["unit"].as_str().unwrap_or("?"),
        );
        pairs.push(Pair {
            index: a["index"].as_u64().unwrap(),
            name: name.clone(),
            form: a["form"].as_str().unwrap_or("?").to_string(),
            rig: rig_margin,
            rtamt: robustness,
        });
    }
    pairs.sort_by_key(|p| p.index);
    println!("{scenario}: margin (rig)  robustness (rtamt {RTAMT_VERSION})");
    for p in &pairs {
        println!(
            "  {:>24e}  {:>24e}  {:10}  {}",
            p.rig, p.rtamt, p.form, p.name
        );
    }
    pairs
}

#[test]
fn the_shipped_requirements_margins_equal_rtamts_robustness() {
    let pairs = compare("rigs/hil/tip-in-requirements.toml", &[], 0);
    // damped, locked up again, no second shunt, clamp force range, rev limiter.
    assert_eq!(pairs.len(), 5, "{pairs:?}");
    assert!(pairs.iter().all(|p| p.rig >= 0.0), "{pairs:?}");
    assert!(pairs.iter().any(|p| p.form == "when"), "{pairs:?}");
}

#[test]
fn every_assessment_form_and_failing_margins_equal_rtamts_robustness() {
    // Three assessments fail: rig test exits 1.
    let pairs = compare("tests/data/rtamt-forms.toml", &[], 1);
    assert_eq!(pairs.len(), 13, "{pairs:?}");
    for form in ["always", "never", "eventually", "when"] {
        assert!(pairs.iter().any(|p| p.form == form), "{form}: {pairs:?}");
    }
    let failing: Vec<&str> = pairs
        .iter()
        .filter(|p| p.rig < 0.0 && p.rtamt < 0.0)
        .map(|p| p.name.as_str())
        .collect();
    // (in file order: the pairs are sorted by their index)
    assert_eq!(
        failing,
        ["damped tight", "no shunt peak", "clutch closes late"],
        "{pairs:?}"
    );
}

/// The falsification benchmark's signal assessments (rigs/falsification/,
/// issue 33): CL5 unperturbed (it holds) and at a falsifying point a
/// search found (every one of its six network knobs needed), and CL8.
#[test]
fn the_benchmarks_margins_equal_rtamts_robustness_holding_and_falsified() {
    let held = compare("rigs/falsification/CL5.toml", &[], 0);
    assert!(held.len() == 1 && held[0].rig > 0.0, "{held:?}");
    let falsified = compare(
        "rigs/falsification/CL5.toml",
        &[
            "links.controller_actuator.delay_ms=4.0",
            "links.controller_actuator.drop_prob=0.02",
            "links.controller_actuator.jitter_ms=2.0",
            "links.sensors_controller.delay_ms=5.0",
            "links.sensors_controller.drop_prob=0.08",
            "links.sensors_controller.jitter_ms=2.0",
        ],
        1,
    );
    assert!(
        falsified.len() == 1 && falsified[0].rig < 0.0,
        "{falsified:?}"
    );
    let cl8 = compare("rigs/falsification/CL8.toml", &[], 0);
    assert!(cl8.len() == 1 && cl8[0].rig > 0.0, "{cl8:?}");
}
