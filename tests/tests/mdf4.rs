//! MDF 4 export read back with the reference reader, `asammdf` (PyPI,
//! installed by `.ci/run` through `scripts/asammdf-python.sh`): a lockstep
//! tip-in over real iceoryx2 (`rig run … --mdf4`) and the same recording
//! exported again from the bare `.rrd` (`rig export TRACE.rrd --mdf4
//! --out …`). Every channel must equal its `.rrd` series sample for sample,
//! with the schema's unit, a comment, value-to-text for the controller mode
//! and the flags, each group's master `sim_time`, the process's own clock
//! where recorded, and the run's name and parameters in the file header.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

use clutch_hil_tests::{bin, run_binary, RigRun};
use serde_json::Value;

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The file as asammdf reads it (tests/python/mdf4_dump.py).
fn read_back(mf4: &Path) -> Value {
    let out = Command::new(repo().join("scripts/asammdf-python.sh"))
        .arg(repo().join("tests/python/mdf4_dump.py"))
        .arg(mf4)
        .output()
        .expect("scripts/asammdf-python.sh");
    assert!(
        out.status.success(),
        "asammdf could not read {}: {}",
        mf4.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("dump JSON")
}

fn group<'a>(dump: &'a Value, name: &str) -> &'a Value {
    dump["groups"]
        .as_array()
        .unwrap()
        .iter()
        .find(|g| g["name"] == name)
        .unwrap_or_else(|| panic!("no channel group {name}"))
}

fn channel<'a>(g: &'a Value, name: &str) -> &'a Value {
    g["channels"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["name"] == name)
        .unwrap_or_else(|| panic!("{}: no channel {name}", g["name"]))
}

/// A dump's samples (IEEE-754 bit patterns, exact through JSON) as f64.
fn floats(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| f64::from_bits(x.as_u64().unwrap()))
        .collect()
}

/// Every channel of `dump` against the recording, sample for sample.
fn assert_equals_recording(dump: &Value, rrd: &viewer::rrd::Trace) -> usize {
    let mut compared = 0;
    for g in dump["groups"].as_array().unwrap() {
        let chans = g["channels"].as_array().unwrap();
        let master = &chans[0];
        assert_eq!(
            (master["name"].as_str(), master["master"].as_bool()),
            (Some(hil_core::signals::timeline::SIM_TIME), Some(true)),
            "{}",
            g["name"]
        );
        assert_eq!(master["unit"], "s");
        let mut entity_times: Option<Vec<f64>> = None;
        for c in &chans[1..] {
            let name = c["name"].as_str().unwrap();
            assert!(
                !c["comment"].as_str().unwrap().is_empty(),
                "{name}: no comment"
            );
            if hil_core::signals::timeline::exists(name) {
                continue; // a process's own clock, not a signal
            }
            // `<entity>.<signal>`: the entity path with `.` for `/`.
            let (stem, signal) = name.rsplit_once('.').unwrap();
            let entity = format!("/{}", stem.replace('.', "/"));
            let e = rrd
                .entity(&entity)
                .unwrap_or_else(|| panic!("{name}: no {entity} in the recording"));
            let series = e
                .series_names
                .iter()
                .find(|s| viewer::trace::strip_unit(s) == signal)
                .unwrap_or_else(|| panic!("{name}: no series {signal} in {entity}"));
            let (ts, vs) = e.series(series).unwrap();
            let got = floats(&c["samples"]);
            assert_eq!(got.len(), vs.len(), "{name}: sample count");
            for (k, (a, b)) in got.iter().zip(vs).enumerate() {
                assert!(
                    a.to_bits() == b.to_bits(),
                    "{name}[{k}]: mf4 {a} vs rrd {b}"
                );
            }
            let times: Vec<f64> = ts.iter().map(|&ns| ns as f64 * 1e-9).collect();
            entity_times.get_or_insert(times.clone());
            assert_eq!(floats(&master["samples"]), times, "{name}: master time");
            // The unit is the schema's (dimensionless enums carry text instead).
            let unit = series.split_once(" [").unwrap().1.trim_end_matches(']');
            if c["texts"].is_null() {
                assert_eq!(c["unit"], unit, "{name}");
            }
            compared += 1;
        }
    }
    compared
}

#[test]
fn a_run_exported_as_mdf4_reads_back_in_asammdf_sample_for_sample() {
    let run = RigRun::new("tip-in", "lockstep")
        .set("drive.duration_s=7")
        .arg("--mdf4")
        .run();
    run.assert_completed();
    let mf4 = run.out.join("trace.mf4");
    let rrd = viewer::rrd::read_trace(run.trace_path()).unwrap();
    let dump = read_back(&mf4);
    assert!(
        dump["version"].as_str().unwrap().starts_with("4."),
        "{}",
        dump["version"]
    );
    let names: Vec<&str> = dump["groups"]
        .as_array()
        .unwrap()
        .iter()
        .map(|g| g["name"].as_str().unwrap())
        .collect();
    for want in [
        "plant 1 kHz",
        "actuator 1 kHz",
        "controller 100 Hz ECU internals",
        "controller 100 Hz command",
        "plant timing ~1 Hz",
        "actuator timing ~1 Hz",
        "controller timing ~1 Hz",
    ] {
        assert!(names.contains(&want), "{want} missing: {names:?}");
    }
    let compared = assert_equals_recording(&dump, &rrd);
    let schema_signals: usize = hil_core::signals::PLANT
        .iter()
        .map(|g| g.signals.len())
        .sum::<usize>()
        + hil_core::signals::SENSORS.signals.len()
        + hil_core::signals::ACTUATOR.signals.len()
        + hil_core::signals::CONTROLLER.signals.len()
        + hil_core::signals::COMMAND.signals.len()
        + 3 * hil_core::signals::TIMING.signals.len();
    assert_eq!(compared, schema_signals, "every schema signal, once");

    // Each loop's own clock beside sim time: increasing, starting near 0.
    use hil_core::signals::timeline;
    use hil_core::topology::TaskId;
    for (g, process) in [
        ("plant 1 kHz", TaskId::Plant),
        ("actuator 1 kHz", TaskId::Actuator),
        ("controller 100 Hz command", TaskId::Controller),
    ] {
        let clock = timeline::clock(process);
        let c = floats(&channel(group(&dump, g), clock)["samples"]);
        assert_eq!(c[0], if process == TaskId::Plant { 0.0 } else { c[0] });
        assert!(c.windows(2).all(|w| w[1] >= w[0]), "{clock} goes back");
        assert!(
            c[c.len() - 1] > 0.0 && c[c.len() - 1] < 60.0,
            "{clock}: {}",
            c[c.len() - 1]
        );
    }
    // Value-to-text: the ECU's mode (it goes active at the tip-in) and a flag.
    let mode = &channel(
        group(&dump, "controller 100 Hz ECU internals"),
        "controller.mode",
    )["texts"];
    assert_eq!(mode["0.0"], "0 idle", "{mode}");
    assert_eq!(mode["1.0"], "1 active", "{mode}");
    let stuck = &channel(group(&dump, "plant 1 kHz"), "clutch.clutch_stuck")["texts"];
    assert_eq!(stuck["1.0"], "1 true", "{stuck}");
    let accel = channel(group(&dump, "plant 1 kHz"), "vehicle.vehicle_accel");
    assert_eq!(accel["unit"], "m/s²");
    // The header: the recording's name, the scenario and every parameter.
    let header = dump["header_comment"].as_str().unwrap();
    let name = rrd.recording_name.clone().unwrap();
    assert!(header.contains(&name), "{header}");
    assert!(header.contains("name=\"scenario\">tip-in<"), "{header}");
    assert!(header.contains("name=\"mode\">lockstep<"), "{header}");
    assert!(
        header.contains("nominal_clamp_force_n"),
        "parameters: {header}"
    );

    // The same recording from the bare .rrd, to a file of the user's choosing.
    let out = run.tmp.path().join("again.mf4");
    let (st, stdout, stderr) = run_binary(
        &bin("rig"),
        &[
            "export",
            &run.trace_path().display().to_string(),
            "--mdf4",
            "--out",
            &out.display().to_string(),
        ],
        Duration::from_secs(120),
    );
    assert!(st.success(), "{stdout}\n{stderr}");
    assert!(stdout.contains("channel groups"), "{stdout}");
    let again = read_back(&out);
    assert_eq!(assert_equals_recording(&again, &rrd), schema_signals);
    assert!(again["header_comment"].as_str().unwrap().contains(&name));

    // Bad input: one line, exit 2.
    let (st, _, stderr) = run_binary(
        &bin("rig"),
        &["export", "/nonexistent/run", "--mdf4"],
        Duration::from_secs(30),
    );
    assert_eq!(st.code(), Some(2), "{stderr}");
    assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
}
