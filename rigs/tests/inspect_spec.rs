//! `rig inspect` reads the run spec beside a recording: a `run.json` that is
//! there but broken is bad input naming it (exit 2), never silently replaced
//! by the built-in tip-in's parameters; a bare `.rrd` without one uses those
//! defaults and says so.

use std::path::Path;
use std::process::Command;

fn inspect(trace: &Path) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_rig"))
        .args(["inspect", &trace.display().to_string()])
        .output()
        .unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn a_broken_run_json_is_bad_input_and_a_missing_one_is_said() {
    let golden = Path::new(env!("CARGO_MANIFEST_DIR")).join("hil/golden/tip-in-none.rrd");
    let dir = tempfile::tempdir().unwrap();
    let trace = dir.path().join("trace.rrd");
    std::fs::copy(&golden, &trace).unwrap();

    let (code, stdout, stderr) = inspect(&trace);
    assert_eq!(code, 0, "{stdout}\n{stderr}");
    assert!(
        stderr.contains("no run.json beside") && stderr.contains("built-in tip-in"),
        "{stderr}"
    );

    std::fs::write(dir.path().join("run.json"), "{ not json").unwrap();
    let (code, stdout, stderr) = inspect(&trace);
    assert_eq!(code, 2, "{stdout}\n{stderr}");
    assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
    assert!(
        stderr.contains("run.json") && stderr.contains("not a run spec"),
        "{stderr}"
    );
    assert!(
        stdout.is_empty(),
        "nothing is reported from wrong parameters: {stdout}"
    );
}
