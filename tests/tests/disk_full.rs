//! A run into a full disk (ENOSPC): the real rig, lockstep, writing into a
//! 2 MiB tmpfs that the trace fills before the run ends.
//!
//! Needs root (it mounts the tmpfs), as `.ci/run` runs; as another user it
//! fails and says so rather than passing without checking anything.

use std::path::{Path, PathBuf};
use std::process::Command;

use clutch_hil_tests::{is_root, RigRun};

/// A small tmpfs mounted on a fresh temporary folder; unmounted on drop.
struct Tmpfs {
    dir: tempfile::TempDir,
}

impl Tmpfs {
    fn mount(size: &str) -> Tmpfs {
        let dir = tempfile::Builder::new()
            .prefix("clutch-hil-enospc-")
            .tempdir()
            .expect("tempdir");
        let out = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"])
            .arg(dir.path())
            .output()
            .expect("running mount");
        assert!(
            out.status.success(),
            "mount -t tmpfs -o size={size} failed: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        Tmpfs { dir }
    }

    fn path(&self) -> &Path {
        self.dir.path()
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(self.dir.path()).status();
    }
}

fn files_in(dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .collect();
    v.sort();
    v
}

#[test]
fn a_run_into_a_full_disk_names_the_file_keeps_the_trace_and_leaves_no_temp_files() {
    assert!(
        is_root(),
        "this test mounts a 2 MiB tmpfs (mount -t tmpfs) and must run as root, as .ci/run does"
    );
    let fs = Tmpfs::mount("2m");
    let out = fs.path().join("run");
    let run = RigRun::new("tip-in", "lockstep").out_dir(&out).run();
    let files = files_in(&out);
    let context = format!("stderr:\n{}\nfiles: {files:?}", run.stderr);

    // Exit 1 (a run that failed), with one error line naming a file of the
    // run and the reason.
    assert_eq!(run.status.code(), Some(1), "{context}");
    let line = run
        .stderr
        .lines()
        .find(|l| l.starts_with("error: "))
        .unwrap_or_else(|| panic!("no error line; {context}"));
    assert!(
        line.contains("No space left on device"),
        "the error must give the reason: {line}"
    );
    let named = line
        .strip_prefix("error: ")
        .and_then(|rest| rest.split(": ").next())
        .map(PathBuf::from)
        .unwrap_or_default();
    assert!(
        named.starts_with(&out) && named.file_name().is_some(),
        "the error must name the file it could not write (in {}): {line}",
        out.display()
    );

    // Nothing half-written is left behind: no temporary files, and every
    // JSON file that exists parses.
    for f in &files {
        let name = f.file_name().unwrap().to_string_lossy().to_string();
        assert!(!name.ends_with(".tmp"), "{name} left behind; {context}");
        if name.ends_with(".json") {
            let text = std::fs::read_to_string(f).unwrap();
            serde_json::from_str::<serde_json::Value>(&text)
                .unwrap_or_else(|e| panic!("{name} is not complete JSON ({e}); {context}"));
        }
    }

    // The trace written so far stays readable, up to the tick the disk filled.
    let trace_path = out.join("trace.rrd");
    let trace = viewer::rrd::read_trace(&trace_path)
        .unwrap_or_else(|e| panic!("{}: {e:#}; {context}", trace_path.display()));
    let vehicle = trace.entity("/vehicle").expect("/vehicle in the trace");
    assert!(
        vehicle.len() >= 1000,
        "the partial trace holds only {} plant rows",
        vehicle.len()
    );
    assert!(
        vehicle.tick.iter().enumerate().all(|(i, &k)| k == i as i64),
        "the rows of the partial trace are not ticks 0, 1, 2, ..."
    );
    assert!(
        vehicle.len() < 10_000,
        "the disk did not fill: the whole 10 s run fitted into 2 MiB"
    );
}
