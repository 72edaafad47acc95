//! FMI, end to end through the `rig` binary: the driveline exported as an
//! FMU (validated and simulated by fmpy, a tool no one here wrote), the
//! exported FMU as the rig's plant (the same run, bit for bit), a foreign FMU
//! (a point-mass car in C, built here) with its gaps named, every bad FMU
//! refused before the run, and a doStep that fails mid-run.

use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

use clutch_hil_tests::{repo, rig, RigRun};
use serde_json::Value;

/// The exported driveline FMU, FMI 2.0 (written once for all tests).
fn exported() -> &'static Path {
    static FMU: OnceLock<PathBuf> = OnceLock::new();
    FMU.get_or_init(|| export("2"))
}

/// The same, FMI 3.0.
fn exported_fmi3() -> &'static Path {
    static FMU: OnceLock<PathBuf> = OnceLock::new();
    FMU.get_or_init(|| export("3"))
}

fn export(fmi: &str) -> PathBuf {
    let fmu = fixtures_dir().join(format!("driveline-fmi{fmi}.fmu"));
    let out = fmu.display().to_string();
    let (code, stdout, stderr) = rig(&["fmu", "export", "--fmi", fmi, "--out", &out]);
    assert_eq!(code, 0, "rig fmu export: {stdout}{stderr}");
    assert!(
        stdout.contains(&format!("FMI {fmi}.0 co-simulation")),
        "{stdout}"
    );
    fmu
}

/// A folder that lives as long as the test process (the FMUs in it are
/// shared by the tests).
fn fixtures_dir() -> &'static Path {
    static DIR: OnceLock<tempfile::TempDir> = OnceLock::new();
    DIR.get_or_init(|| {
        tempfile::Builder::new()
            .prefix("clutch-hil-fmu-")
            .tempdir()
            .expect("tempdir")
    })
    .path()
}

/// The foreign FMU: tests/fixtures/fmu/point_mass.{c,xml}, compiled with
/// the system C compiler and zipped.
fn point_mass() -> &'static Path {
    static FMU: OnceLock<PathBuf> = OnceLock::new();
    FMU.get_or_init(|| {
        let src = repo().join("tests/fixtures/fmu");
        let so = fixtures_dir().join("point_mass.so");
        let st = Command::new("cc")
            .args(["-shared", "-fPIC", "-O2", "-o"])
            .arg(&so)
            .arg(src.join("point_mass.c"))
            .arg("-lm")
            .status()
            .expect("cc");
        assert!(st.success(), "cc point_mass.c");
        let fmu = fixtures_dir().join("point_mass.fmu");
        write_zip(
            &fmu,
            &[
                (
                    "modelDescription.xml",
                    std::fs::read(src.join("point_mass.xml")).unwrap(),
                ),
                (
                    "binaries/linux64/point_mass.so",
                    std::fs::read(&so).unwrap(),
                ),
            ],
        );
        fmu
    })
}

/// The point mass's variables for the rig's signals.
const POINT_MASS_MAP: [&str; 7] = [
    "plant.fmu_map.engine_torque_demand=T_eng",
    "plant.fmu_map.clamp_force=F_clamp",
    "plant.fmu_map.engine_speed=w_eng",
    "plant.fmu_map.wheel_speed=w_wheel",
    "plant.fmu_map.vehicle_speed=v",
    "plant.fmu_map.vehicle_accel=a",
    "plant.fmu_map.engine_torque=T_out",
];

fn write_zip(path: &Path, files: &[(&str, Vec<u8>)]) {
    let mut z = zip::ZipWriter::new(std::fs::File::create(path).unwrap());
    for (name, bytes) in files {
        z.start_file(*name, zip::write::SimpleFileOptions::default())
            .unwrap();
        z.write_all(bytes).unwrap();
    }
    z.finish().unwrap();
}

/// `src`'s files, each passed through `edit` (None drops it), as `name`.
fn rezip(
    src: &Path,
    name: &str,
    edit: impl Fn(&str, Vec<u8>) -> Option<(String, Vec<u8>)>,
) -> PathBuf {
    let mut z = zip::ZipArchive::new(std::fs::File::open(src).unwrap()).unwrap();
    let mut files = Vec::new();
    for i in 0..z.len() {
        let mut f = z.by_index(i).unwrap();
        let mut bytes = Vec::new();
        f.read_to_end(&mut bytes).unwrap();
        if let Some(kept) = edit(f.name(), bytes) {
            files.push(kept);
        }
    }
    let out = fixtures_dir().join(name);
    let refs: Vec<(&str, Vec<u8>)> = files.iter().map(|(n, b)| (n.as_str(), b.clone())).collect();
    write_zip(&out, &refs);
    out
}

/// The exported FMU with its model description changed by `f`.
fn with_description(name: &str, f: impl Fn(String) -> String) -> PathBuf {
    rezip(exported(), name, |n, b| {
        Some(if n == "modelDescription.xml" {
            (n.to_string(), f(String::from_utf8(b).unwrap()).into_bytes())
        } else {
            (n.to_string(), b)
        })
    })
}

/// `text` with each line `edit` returns a replacement for (it sees the
/// line and the one before) replaced.
fn lines_edited(text: &str, edit: impl Fn(&str, &str) -> Option<String>) -> String {
    let mut previous = "";
    let mut out = String::new();
    for line in text.lines() {
        out.push_str(&edit(line, previous).unwrap_or_else(|| line.to_string()));
        out.push('\n');
        previous = line;
    }
    out
}

fn fmpy(args: &[&str]) -> String {
    let out = Command::new(repo().join("scripts/fmpy-python.sh"))
        .args(args)
        .output()
        .expect("scripts/fmpy-python.sh");
    assert!(
        out.status.success(),
        "fmpy {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

fn fmu_set(fmu: &Path) -> String {
    format!("plant.fmu={}", fmu.display())
}

#[test]
fn fmpy_validates_the_exported_fmus_and_reproduces_the_rigs_trace() {
    let run = RigRun::new("tip-in", "inprocess").arg("--csv").run();
    run.assert_completed();
    let csv = run.out.join("plant_1khz.csv");
    for fmu in [exported(), exported_fmi3()] {
        let out = fmpy(&[
            repo().join("scripts/fmpy-compare.py").to_str().unwrap(),
            fmu.to_str().unwrap(),
            csv.to_str().unwrap(),
        ]);
        let r: Value = serde_json::from_str(out.lines().last().unwrap()).unwrap();
        assert_eq!(
            r["problems"],
            serde_json::json!([]),
            "{fmu:?}: fmpy validate: {r}"
        );
        assert_eq!(
            r["samples"],
            serde_json::json!([10000, 10000]),
            "{fmu:?}: {r}"
        );
        for signal in ["vehicle_accel", "clutch_slip_speed"] {
            // simulate_fmu interpolates the recorded inputs at its own
            // communication times: equal within 1e-9 of the signal's range.
            let rel = r["simulate_fmu"][signal]["max_rel_to_range"]
                .as_f64()
                .unwrap();
            assert!(
                rel <= 1e-9,
                "{fmu:?}: {signal}: simulate_fmu differs by {rel} of its range: {r}"
            );
            // Each tick's inputs set exactly: the rig's bits.
            assert_eq!(
                r["exact_inputs"][signal]["bit_equal_samples"], 10000,
                "{fmu:?}: {signal}: {r}"
            );
        }
    }
}

#[test]
fn the_exported_fmu_as_the_plant_gives_the_builtin_plants_run() {
    let builtin = RigRun::new("tip-in", "inprocess").arg("--csv").run();
    builtin.assert_completed();
    for mode in ["inprocess", "lockstep"] {
        let fmu = RigRun::new("tip-in", mode)
            .set(&fmu_set(exported()))
            .arg("--csv")
            .run();
        fmu.assert_completed();
        assert_eq!(fmu.metrics(), builtin.metrics(), "{mode}: metrics");
        assert_eq!(
            fmu.summary()["warnings"],
            builtin.summary()["warnings"],
            "{mode}"
        );
        for csv in ["plant_1khz.csv", "controller_100hz.csv"] {
            let a = std::fs::read(builtin.out.join(csv)).unwrap();
            let b = std::fs::read(fmu.out.join(csv)).unwrap();
            assert!(a == b, "{mode}: {csv} differs from the built-in plant's");
        }
        let run_json: Value =
            serde_json::from_str(&std::fs::read_to_string(fmu.out.join("run.json")).unwrap())
                .unwrap();
        assert_eq!(
            run_json["plant"]["fmu"],
            exported().display().to_string(),
            "run.json names the FMU by its absolute path"
        );
    }
}

#[test]
fn a_foreign_fmu_runs_mapped_with_its_gaps_named_and_their_metrics_null() {
    let mut run = RigRun::new("tip-in", "inprocess").set(&fmu_set(point_mass()));
    for m in POINT_MASS_MAP {
        run = run.set(m);
    }
    let out = run.run();
    out.assert_completed();
    let s = out.summary();
    let warning = s["warnings"]
        .as_array()
        .unwrap()
        .iter()
        .find(|w| w["kind"] == "plant-signals-missing")
        .unwrap_or_else(|| panic!("no plant-signals-missing warning: {}", s["warnings"]));
    let detail = warning["detail"].as_str().unwrap();
    for gap in [
        "clutch_work",
        "clutch_slip_speed",
        "clutch_stuck",
        "road_gradient",
        "gear",
    ] {
        assert!(detail.contains(gap), "{gap} not named: {detail}");
    }
    let m = out.metrics();
    for null in [
        "clutch_work_j",
        "clutch_slip_rad",
        "max_slip_speed_rad_s",
        "lockup_time_s",
        "final_slip_rad_s",
        "engine_flare_rad_s",
    ] {
        assert!(m[null].is_null(), "{null} should be null: {}", m[null]);
    }
    // What the point mass does give is measured: the car accelerates.
    assert!(m["accel_final_mps2"].as_f64().unwrap() > 0.5, "{m}");
    assert_eq!(s["trace"]["samples"], 10000);
}

#[test]
fn a_step_that_fails_mid_run_ends_it_with_a_fault_and_the_trace_up_to_it() {
    for (mode, status) in [("inprocess", 3), ("lockstep", 2)] {
        let mut run = RigRun::new("tip-in", mode)
            .set(&fmu_set(point_mass()))
            .set("plant.fmu_params.fail_at=2.0")
            .set(&format!("plant.fmu_params.fail_status={status}"));
        for m in POINT_MASS_MAP {
            run = run.set(m);
        }
        let out = run.run();
        assert_eq!(out.status.code(), Some(1), "{mode}: {}", out.stderr);
        let s = out.summary();
        assert_eq!(s["outcome"], "failed", "{mode}");
        let faults = s["faults"].as_array().unwrap();
        assert_eq!(
            faults.len(),
            1,
            "{mode}: one fault, the model's: {faults:?}"
        );
        let f = &faults[0];
        assert_eq!(f["kind"], "model-failed", "{mode}");
        assert_eq!(f["process"], "plant");
        assert_eq!(f["t_s"], 2.0, "{mode}");
        let detail = f["detail"].as_str().unwrap();
        let word = if status == 2 { "Discard" } else { "Error" };
        assert!(
            detail.contains("fmi2DoStep at t = 2.000 s") && detail.contains(word),
            "{mode}: {detail}"
        );
        // The trace holds every tick up to the failure, and reads back.
        assert_eq!(s["trace"]["samples"], 2001, "{mode}");
        assert_eq!(s["trace"]["dropped"], 0, "{mode}");
        let trace = out.trace_path().display().to_string();
        let (code, stdout, stderr) = rig(&["inspect", &trace]);
        assert_eq!(code, 0, "{mode}: rig inspect: {stdout}{stderr}");
    }
}

/// `rig run tip-in --set plant.fmu=… [sets]`: exit 2 and one line naming
/// the FMU (or the key) and the reason, before anything runs.
fn refused(fmu: &Path, sets: &[&str], says: &[&str]) {
    let out_dir = fixtures_dir().join(format!(
        "refused-{}",
        fmu.file_stem().unwrap().to_string_lossy()
    ));
    let out = out_dir.display().to_string();
    let set = fmu_set(fmu);
    let mut args = vec![
        "run",
        "tip-in",
        "--mode",
        "inprocess",
        "--out",
        &out,
        "--set",
        &set,
    ];
    for s in sets {
        args.extend(["--set", s]);
    }
    let (code, stdout, stderr) = rig(&args);
    assert_eq!(code, 2, "{fmu:?} {sets:?}: exit {code}: {stdout}{stderr}");
    assert_eq!(stderr.trim().lines().count(), 1, "one line: {stderr}");
    assert!(stderr.contains("plant.fmu"), "names the key: {stderr}");
    for s in says {
        assert!(stderr.contains(s), "{stderr} should say {s:?}");
    }
    assert!(!out_dir.join("trace.rrd").exists(), "nothing ran");
}

#[test]
fn a_bad_fmu_is_refused_before_the_run_naming_the_fmu_and_the_variable() {
    let dir = fixtures_dir();
    let text = dir.join("not-a-zip.fmu");
    std::fs::write(&text, "this is not an FMU").unwrap();
    refused(&text, &[], &["not-a-zip.fmu", "not an FMU"]);
    refused(
        &dir.join("absent.fmu"),
        &[],
        &["absent.fmu", "no such file"],
    );

    let no_description = rezip(exported(), "no-description.fmu", |n, b| {
        (n != "modelDescription.xml").then(|| (n.to_string(), b))
    });
    refused(
        &no_description,
        &[],
        &["no-description.fmu", "modelDescription.xml"],
    );

    let fmi1 = with_description("fmi1.fmu", |x| {
        x.replace(r#"fmiVersion="2.0""#, r#"fmiVersion="1.0""#)
    });
    refused(&fmi1, &[], &["fmi1.fmu", "FMI 1.0 is not supported"]);

    let me_only = with_description("me-only.fmu", |x| {
        lines_edited(&x, |line, _| {
            line.trim_start()
                .starts_with("<CoSimulation ")
                .then(|| r#"  <ModelExchange modelIdentifier="clutch_driveline"/>"#.to_string())
        })
    });
    refused(&me_only, &[], &["me-only.fmu", "model exchange only"]);

    let windows = rezip(exported(), "win64.fmu", |n, b| {
        Some(match n.strip_prefix("binaries/linux64/") {
            Some(so) => (format!("binaries/win64/{}", so.replace(".so", ".dll")), b),
            None => (n.to_string(), b),
        })
    });
    refused(
        &windows,
        &[],
        &[
            "win64.fmu",
            "no binary for this platform",
            "binaries/linux64/clutch_driveline.so",
            "win64",
        ],
    );

    refused(
        exported(),
        &["plant.fmu_map.vehicle_accel=car.a"],
        &["driveline-fmi2.fmu", "variable car.a", "not in the FMU"],
    );
    refused(
        exported(),
        &["plant.fmu_map.no_such_signal=x"],
        &["plant.fmu_map.no_such_signal", "not a plant signal"],
    );
    refused(
        exported(),
        &["plant.fmu_params.no_such_parameter=1"],
        &["variable no_such_parameter", "not a parameter of the FMU"],
    );

    let rpm = with_description("rpm.fmu", |x| {
        lines_edited(&x, |line, previous| {
            previous
                .contains(r#"<ScalarVariable name="engine_speed""#)
                .then(|| line.replace(r#"unit="rad/s""#, r#"unit="rpm""#))
        })
    });
    refused(
        &rpm,
        &[],
        &[
            "rpm.fmu",
            "variable engine_speed",
            r#"unit "rpm" does not fit engine_speed"#,
        ],
    );

    // An input mapped onto an output: the causality is named.
    refused(
        exported(),
        &["plant.fmu_map.clamp_force=vehicle_accel"],
        &["variable vehicle_accel", "causality Output"],
    );
}

/// fmpy drives the FMU with the actuator inside: a clamp-force command
/// released from N_0 to 0 at 0.5 s.
const RELEASE_IN_FMPY: &str = r#"
import sys, json
import numpy as np
from fmpy import simulate_fmu
from fmpy.validation import validate_fmu
fmu = sys.argv[1]
t = np.arange(0, 1.0, 0.001)
inputs = np.array(list(zip(t, np.where(t < 0.5, 4000.0, 0.0), np.full_like(t, 10.0), np.full_like(t, 2, dtype=np.int32))),
                  dtype=[("time", float), ("clamp_force_cmd", float), ("engine_torque_demand", float), ("gear", np.int32)])
res = simulate_fmu(fmu, fmi_type="CoSimulation", stop_time=0.999, output_interval=0.001, input=inputs,
                   output=["clamp_force", "clutch_slip_speed"])
f = res["clamp_force"]
released = res["time"][(res["time"] > 0.5) & (f <= 0.02 * 4000)]
print(json.dumps({"problems": validate_fmu(fmu),
                  "release_s": float(released[0] - 0.5) if len(released) else None,
                  "max_slip": float(np.abs(res["clutch_slip_speed"]).max())}))
"#;

#[test]
fn the_fmu_with_the_actuator_validates_and_releases_in_the_papers_0_1_s() {
    for fmi in ["2", "3"] {
        let fmu = fixtures_dir().join(format!("with-actuator-fmi{fmi}.fmu"));
        let out = fmu.display().to_string();
        let (code, stdout, stderr) = rig(&[
            "fmu",
            "export",
            "--with-actuator",
            "--fmi",
            fmi,
            "--out",
            &out,
        ]);
        assert_eq!(code, 0, "rig fmu export --with-actuator: {stdout}{stderr}");
        let r: Value =
            serde_json::from_str(fmpy(&["-c", RELEASE_IN_FMPY, &out]).lines().last().unwrap())
                .unwrap();
        assert_eq!(r["problems"], serde_json::json!([]), "FMI {fmi}: {r}");
        // The actuator's stroke (0.1 s to within 2 %, paper §3.7) and lag.
        let release = r["release_s"].as_f64().unwrap_or(f64::NAN);
        assert!(
            (0.09..=0.12).contains(&release),
            "FMI {fmi}: release in {release} s: {r}"
        );
        // Released, the clutch slips.
        assert!(r["max_slip"].as_f64().unwrap() > 5.0, "FMI {fmi}: {r}");
    }
}

#[test]
fn a_relative_fmu_path_is_the_scenario_files_and_run_json_holds_it_absolute() {
    let dir = fixtures_dir().join("scenario-dir");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::copy(exported(), dir.join("car.fmu")).unwrap();
    let file = dir.join("tip-in-fmu.toml");
    std::fs::write(
        &file,
        "[drive]\ngear = 2\nduration_s = 1.0\nengine_torque = [[0.5, 10.0], [0.6, 90.0]]\n[plant]\nfmu = \"car.fmu\"\n",
    )
    .unwrap();
    // A map key given with --set leaves the path where the file wrote it.
    let (code, stdout, stderr) = rig(&[
        "resolve",
        file.to_str().unwrap(),
        "--set",
        "plant.fmu_map.vehicle_accel=vehicle_accel",
    ]);
    assert_eq!(code, 0, "{stdout}{stderr}");
    let spec: Value = serde_json::from_str(&stdout).unwrap();
    assert_eq!(
        spec["plant"]["fmu"],
        dir.join("car.fmu").display().to_string(),
        "{stdout}"
    );
}
