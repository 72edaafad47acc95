//! The rig's children: finding the sibling binaries, the instance-id slot,
//! spawning, signalling and reaping.

use std::fs::File;
use std::os::unix::process::{CommandExt, ExitStatusExt};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use hil_bus::services;

use crate::error::bad;
use crate::summary::Process;

/// The directory holding the rig's sibling binaries.
pub fn sibling(name: &str) -> anyhow::Result<PathBuf> {
    let exe = std::env::current_exe()?;
    let mut dirs = vec![];
    if let Some(d) = exe.parent() {
        dirs.push(d.to_path_buf());
        // Test binaries live in target/<profile>/deps.
        if let Some(p) = d.parent() {
            dirs.push(p.to_path_buf());
        }
    }
    for d in &dirs {
        let p = d.join(name);
        if p.is_file() {
            return Ok(p);
        }
    }
    // Started by `cargo run` on a fresh clone: build the siblings once, so
    // the README's single command is enough.
    if let (Ok(cargo), Ok(manifest_dir)) =
        (std::env::var("CARGO"), std::env::var("CARGO_MANIFEST_DIR"))
    {
        static BUILT: std::sync::Once = std::sync::Once::new();
        let mut ok = false;
        BUILT.call_once(|| {
            eprintln!("rig: building the sibling binaries (plant-rt, actuator-model, controller-rt, viewer) ...");
            let release = exe.parent().is_some_and(|d| d.ends_with("release"));
            let mut cmd = Command::new(&cargo);
            cmd.args(["build", "--workspace", "--bins", "--manifest-path"]).arg(Path::new(&manifest_dir).join("../Cargo.toml"));
            if release {
                cmd.arg("--release");
            }
            ok = cmd.status().map(|s| s.success()).unwrap_or(false);
        });
        if ok {
            for d in &dirs {
                let p = d.join(name);
                if p.is_file() {
                    return Ok(p);
                }
            }
        }
    }
    anyhow::bail!("cannot find the `{name}` binary next to {} (build the workspace: cargo build --release --workspace)", exe.display())
}

/// Holds an instance-id slot (rig0, rig1, …) for the run: ids are reused
/// (iceoryx2 leaves one tiny file per prefix) and two rigs never share one.
pub struct InstanceLock {
    pub id: String,
    _file: File,
}

pub fn lock_instance(requested: Option<&str>) -> anyhow::Result<InstanceLock> {
    // Per user (bus::services::runtime_dir): another user's rigs neither
    // block nor see ours.
    let dir = services::runtime_subdir("locks").map_err(|e| anyhow::anyhow!("{e}"))?;
    let try_lock = |id: &str| -> anyhow::Result<Option<InstanceLock>> {
        let path = dir.join(format!("{id}.lock"));
        let f = File::create(&path).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
        // An exclusive advisory lock (flock), released when the file closes,
        // also when the rig is killed.
        match f.try_lock() {
            Ok(()) => Ok(Some(InstanceLock {
                id: id.to_string(),
                _file: f,
            })),
            Err(std::fs::TryLockError::WouldBlock) => Ok(None),
            Err(std::fs::TryLockError::Error(e)) => {
                Err(anyhow::anyhow!("{}: cannot lock: {e}", path.display()))
            }
        }
    };
    if let Some(id) = requested {
        services::validate_instance_id(id).map_err(|e| bad(format!("--instance: {e}")))?;
        return try_lock(id)?.ok_or_else(|| {
            bad(format!(
                "--instance {id}: another rig is running with this instance id"
            ))
        });
    }
    for n in 0..64 {
        if let Some(l) = try_lock(&format!("rig{n}"))? {
            return Ok(l);
        }
    }
    anyhow::bail!("no free rig instance slot (64 rigs running?)")
}

/// One child process the rig owns (spawn, poll, signal, restart, reap).
pub struct Proc {
    pub process: Process,
    /// Its binary (`plant-rt`, ...).
    pub(super) name: &'static str,
    pub child: Option<Child>,
    pub exit: Option<ExitStatus>,
    args: Vec<String>,
    log: PathBuf,
}

impl Proc {
    pub fn spawn(process: Process, args: Vec<String>, dir: &Path) -> anyhow::Result<Proc> {
        let name = process.binary();
        let log = dir.join(format!("{name}.log"));
        let mut p = Proc {
            process,
            name,
            child: None,
            exit: None,
            args,
            log,
        };
        p.start()?;
        Ok(p)
    }

    pub(super) fn start(&mut self) -> anyhow::Result<()> {
        let exe = sibling(self.name)?;
        let log = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&self.log)?;
        let mut cmd = Command::new(exe);
        cmd.args(&self.args)
            .stdin(Stdio::null())
            .stdout(log.try_clone()?)
            .stderr(log);
        // Children die with the rig (SIGTERM lets them flush).
        // SAFETY: the closure runs between fork and exec and only calls
        // prctl, which is async-signal-safe; it allocates nothing.
        unsafe {
            cmd.pre_exec(|| {
                libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM);
                Ok(())
            });
        }
        self.child = Some(cmd.spawn()?);
        self.exit = None;
        Ok(())
    }

    /// Reap if it exited; returns the status the first time it is seen.
    pub fn poll(&mut self) -> Option<ExitStatus> {
        let child = self.child.as_mut()?;
        match child.try_wait() {
            Ok(Some(st)) => {
                self.child = None;
                self.exit = Some(st);
                Some(st)
            }
            _ => None,
        }
    }

    pub fn running(&self) -> bool {
        self.child.is_some()
    }

    pub fn signal(&self, sig: i32) {
        if let Some(c) = &self.child {
            // SAFETY: kill takes only a pid and a signal number. The child is
            // not reaped yet (`child` is Some), so its pid cannot be reused.
            unsafe { libc::kill(c.id() as i32, sig) };
        }
    }

    /// Wait up to `timeout`, then SIGTERM, then SIGKILL; always reaps.
    pub fn finish(&mut self, timeout: Duration) {
        let t0 = Instant::now();
        let mut termed = false;
        while self.running() {
            if self.poll().is_some() {
                break;
            }
            if t0.elapsed() > timeout && !termed {
                self.signal(libc::SIGTERM);
                termed = true;
            }
            if t0.elapsed() > timeout * 2 + Duration::from_secs(1) {
                self.signal(libc::SIGKILL);
                if let Some(mut c) = self.child.take() {
                    self.exit = c.wait().ok();
                }
                break;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    pub fn log_text(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }
}

pub fn describe(st: &ExitStatus) -> String {
    match (st.code(), st.signal()) {
        (Some(c), _) => format!("exit code {c}"),
        (None, Some(s)) => format!(
            "killed by signal {s}{}",
            if s == 9 { " (SIGKILL)" } else { "" }
        ),
        _ => "unknown".into(),
    }
}
