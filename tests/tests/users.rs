//! Several users, one machine: root and a second, non-root user
//! (`clutch-hil-ci`, created here with useradd) run `rig run` with the
//! default instance id at the same time. Each gets its own runtime directory
//! (iceoryx2 root, lock files) and shared-memory names, so neither fails
//! with a bare "Permission denied" nor sees the other. A runtime directory
//! that is not the user's is refused with one line naming its path.
//!
//! Needs root (to create the user and switch to it); as another user the
//! test says so and passes without checking anything.

use std::os::unix::fs::{MetadataExt, PermissionsExt};
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

use clutch_hil_tests::{bin, require_binaries, BINARIES};

const USER: &str = "clutch-hil-ci";

fn id(flag: &str) -> u32 {
    let out = Command::new("id").args([flag, USER]).output().expect("id");
    String::from_utf8(out.stdout)
        .unwrap()
        .trim()
        .parse()
        .unwrap_or_else(|_| panic!("id {flag} {USER}"))
}

fn ensure_user() -> (u32, u32) {
    let exists = Command::new("id")
        .arg(USER)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .unwrap()
        .success();
    if !exists {
        let st = Command::new("useradd")
            .args([
                "--system",
                "--no-create-home",
                "--shell",
                "/usr/sbin/nologin",
                USER,
            ])
            .status()
            .expect("useradd");
        // A parallel test process may have created it meanwhile.
        assert!(
            st.success() || Command::new("id").arg(USER).status().unwrap().success(),
            "useradd {USER} failed"
        );
    }
    (id("-u"), id("-g"))
}

/// A `rig` command, as root or (with `as_user`) as the second user, with a
/// clean environment (no root TMPDIR/HOME leaking into the other user).
fn rig(
    bin_dir: &Path,
    as_user: Option<(u32, u32)>,
    args: &[String],
    tmpdir: Option<&Path>,
) -> Command {
    let mut cmd = match as_user {
        Some((uid, gid)) => {
            let mut c = Command::new("setpriv");
            c.args([
                "--reuid",
                &uid.to_string(),
                "--regid",
                &gid.to_string(),
                "--clear-groups",
                "--",
            ]);
            c.arg(bin_dir.join("rig"));
            c
        }
        None => Command::new(bin_dir.join("rig")),
    };
    cmd.args(args)
        .env_clear()
        .env("PATH", "/usr/local/bin:/usr/bin:/bin")
        .stdin(Stdio::null());
    if let Some(t) = tmpdir {
        cmd.env("TMPDIR", t);
    }
    cmd
}

fn outcome(dir: &Path) -> (String, String) {
    let s: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.join("summary.json")).unwrap_or_default(),
    )
    .unwrap_or_default();
    (
        s["outcome"].as_str().unwrap_or("<no summary>").to_string(),
        s["rt"]["instance"].as_str().unwrap_or("").to_string(),
    )
}

fn show(o: &Output) -> String {
    format!(
        "{}\nstderr: {}",
        o.status,
        String::from_utf8_lossy(&o.stderr)
    )
}

#[test]
fn root_and_another_user_run_rigs_side_by_side() {
    assert!(
        clutch_hil_tests::is_root(),
        "this test creates a second user (useradd) and must run as root, as .ci/run does"
    );
    require_binaries();
    let (uid, gid) = ensure_user();
    // The binaries where the other user can run them (the target dir may be under /root).
    let tmp = tempfile::Builder::new()
        .prefix("clutch-hil-users-")
        .tempdir()
        .unwrap();
    std::fs::set_permissions(tmp.path(), std::fs::Permissions::from_mode(0o755)).unwrap();
    let bins = tmp.path().join("bin");
    std::fs::create_dir(&bins).unwrap();
    for b in BINARIES {
        std::fs::copy(bin(b), bins.join(b)).unwrap();
    }
    std::fs::set_permissions(&bins, std::fs::Permissions::from_mode(0o755)).unwrap();
    let (root_out, user_out) = (tmp.path().join("root-run"), tmp.path().join("user-run"));
    std::fs::create_dir(&user_out).unwrap();
    std::os::unix::fs::chown(&user_out, Some(uid), Some(gid)).unwrap();

    let run_args = |out: &Path| -> Vec<String> {
        [
            "run",
            "tip-in",
            "--mode",
            "lockstep",
            "--set",
            "drive.duration_s=1.5",
            "--quiet",
            "--out",
        ]
        .iter()
        .map(|s| s.to_string())
        .chain([out.display().to_string()])
        .collect()
    };
    let root_args = run_args(&root_out);
    let user_args = run_args(&user_out);
    let root_run = rig(&bins, None, &root_args, None)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let user_run = rig(&bins, Some((uid, gid)), &user_args, None)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let (root_o, user_o) = (
        root_run.wait_with_output().unwrap(),
        user_run.wait_with_output().unwrap(),
    );
    assert!(root_o.status.success(), "root: {}", show(&root_o));
    assert!(user_o.status.success(), "{USER}: {}", show(&user_o));
    let (root_outcome, _) = outcome(&root_out);
    let (user_outcome, user_instance) = outcome(&user_out);
    assert_eq!(root_outcome, "completed");
    assert_eq!(user_outcome, "completed");
    // Nobody else of that user runs a rig: it got the default first slot,
    // the same id root's rigs use, without touching root's files.
    assert_eq!(user_instance, "rig0");
    let user_dir = PathBuf::from(format!("/tmp/clutch-hil-{uid}"));
    let meta = std::fs::metadata(&user_dir).unwrap();
    assert_eq!(
        (meta.uid(), meta.mode() & 0o777),
        (uid, 0o700),
        "{}",
        user_dir.display()
    );
    assert!(user_dir.join("iox2").is_dir() && user_dir.join("locks/rig0.lock").is_file());

    // A realtime run of a user without RT permission (no CAP_SYS_NICE,
    // RLIMIT_RTPRIO 0) runs as before, correctly, and says in one line what
    // was refused and how to allow it.
    let rt_out = tmp.path().join("user-rt-run");
    std::fs::create_dir(&rt_out).unwrap();
    std::os::unix::fs::chown(&rt_out, Some(uid), Some(gid)).unwrap();
    let mut rt_args = run_args(&rt_out);
    rt_args[3] = "realtime".into();
    // Not --quiet: the refusal is printed unless the user asked for silence.
    rt_args.retain(|a| a != "--quiet");
    let o = rig(&bins, Some((uid, gid)), &rt_args, None)
        .output()
        .unwrap();
    assert!(o.status.success(), "{USER} realtime: {}", show(&o));
    let err = String::from_utf8_lossy(&o.stderr);
    let refused: Vec<&str> = err
        .lines()
        .filter(|l| l.contains("SCHED_FIFO not permitted"))
        .collect();
    assert_eq!(refused.len(), 1, "{err}");
    assert!(
        refused[0].contains("limits.d") && refused[0].contains("setcap"),
        "{err}"
    );
    assert_eq!(outcome(&rt_out).0, "completed");
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(rt_out.join("summary.json")).unwrap())
            .unwrap();
    assert_eq!(s["rt"]["default"]["rt"], "refused", "{}", s["rt"]);
    assert_eq!(s["rt"]["obtained"]["plant"]["sched_policy"], "SCHED_OTHER");

    // A runtime directory that is not the user's (here: root's, planted in
    // the user's TMPDIR) is refused with one line naming it.
    let planted_tmp = tmp.path().join("planted");
    std::fs::create_dir(&planted_tmp).unwrap();
    std::fs::set_permissions(&planted_tmp, std::fs::Permissions::from_mode(0o777)).unwrap();
    let planted = planted_tmp.join(format!("clutch-hil-{uid}"));
    std::fs::create_dir(&planted).unwrap();
    let o = rig(&bins, Some((uid, gid)), &user_args, Some(&planted_tmp))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{}", show(&o));
    assert_eq!(err.trim().lines().count(), 1, "one line: {err}");
    assert!(
        err.contains(&planted.display().to_string()) && err.contains("owned by uid 0"),
        "{err}"
    );
}
