//! Helpers of the end-to-end tests (`tests/e2e.rs`): find the release
//! binaries, run `rig` in a temporary folder with a unique iceoryx2 instance
//! id, and read what it leaves behind (`summary.json`, `trace.rrd`, logs).
//! The one test harness of the workspace: `rigs/tests` and `viewer/tests`
//! use its instance guard ([`InstanceId`]) too (a dev-dependency).
//!
//! The binaries are not built by `cargo test -p clutch-hil-tests`; build them
//! first with `cargo build --release --workspace --bins`. The test executable
//! is `target/<profile>/deps/<name>-<hash>`, the binaries are in
//! `target/<profile>/`.

use std::path::{Path, PathBuf};
use std::process::{Command, ExitStatus, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};

use serde_json::Value;

/// The binaries the rig needs, plus the rig itself.
pub const BINARIES: [&str; 5] = [
    "rig",
    "plant-rt",
    "actuator-model",
    "controller-rt",
    "viewer",
];

/// The longest a single `rig` invocation may take before the test gives up
/// (a hang, not slowness: a 10 s realtime run takes about 11 s).
pub const RIG_TIMEOUT: Duration = Duration::from_secs(300);

/// The folder holding the workspace binaries (`target/<profile>/`).
pub fn bin_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("current_exe");
    let deps = exe.parent().expect("test executable has a parent folder");
    // target/<profile>/deps/<test>-<hash> → target/<profile>/
    let dir = if deps.file_name().is_some_and(|n| n == "deps") {
        deps.parent().unwrap_or(deps)
    } else {
        deps
    };
    dir.to_path_buf()
}

/// Path of one workspace binary; panics with the build command if missing.
pub fn bin(name: &str) -> PathBuf {
    let p = bin_dir().join(name);
    if !p.is_file() {
        panic!(
            "binary `{name}` not found at {} — build the binaries first: \
             CARGO_TARGET_DIR=<same target dir> cargo build --release --workspace --bins",
            p.display()
        );
    }
    p
}

/// Panics (with the build command) unless every rig binary exists.
pub fn require_binaries() {
    for b in BINARIES {
        bin(b);
    }
}

/// A unique iceoryx2 instance id (`e2e<pid>n<k>`, or `t<pid>-<tag>`), so
/// tests of one process and concurrent test processes never share a
/// namespace. Dropping it removes what iceoryx2 and the rig leave behind per
/// instance id (dead nodes, the instance's files in /dev/shm, the rig's lock
/// file) — only after the rig using it has exited.
#[derive(Debug)]
pub struct InstanceId(String);

impl InstanceId {
    pub fn new() -> InstanceId {
        static NEXT: AtomicU32 = AtomicU32::new(0);
        let n = NEXT.fetch_add(1, Ordering::Relaxed);
        InstanceId(format!("e2e{}n{n}", std::process::id()))
    }

    /// `t<pid>-<tag>`: named after the test, unique per test process.
    pub fn tagged(tag: &str) -> InstanceId {
        let id = format!("t{}-{tag}", std::process::id());
        assert!(id.len() <= 32, "instance id too long: {id}");
        InstanceId(id)
    }

    pub fn as_str(&self) -> &str {
        &self.0
    }

    /// The instance's files in /dev/shm now, sorted.
    pub fn shm_files(&self) -> Vec<String> {
        let prefix = hil_bus::services::instance_prefix(&self.0);
        let mut v: Vec<String> = std::fs::read_dir("/dev/shm")
            .map(|d| {
                d.flatten()
                    .map(|e| e.file_name().to_string_lossy().into_owned())
                    .filter(|n| n.starts_with(&prefix))
                    .collect()
            })
            .unwrap_or_default();
        v.sort();
        v
    }
}

impl Default for InstanceId {
    fn default() -> Self {
        Self::new()
    }
}

impl std::fmt::Display for InstanceId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl Drop for InstanceId {
    fn drop(&mut self) {
        if let Ok(cfg) = hil_bus::services::instance_config(&self.0) {
            let _ = hil_bus::services::cleanup_stale(&cfg);
        }
        for f in self.shm_files() {
            let _ = std::fs::remove_file(Path::new("/dev/shm").join(f));
        }
        // The rig's instance lock file (see rigs' orchestrate::lock_instance).
        if let Ok(dir) = hil_bus::services::runtime_dir() {
            let _ = std::fs::remove_file(dir.join("locks").join(format!("{}.lock", self.0)));
        }
    }
}

/// This user's clutch-hil runtime directory (see `hil_bus::services::runtime_dir`).
pub fn runtime_dir() -> PathBuf {
    hil_bus::services::runtime_dir().expect("runtime dir")
}

/// One `rig run` invocation, to be started with [`RigRun::spawn`] or [`RigRun::run`].
#[derive(Debug, Clone)]
pub struct RigRun {
    pub scenario: String,
    pub mode: String,
    pub controller: Option<String>,
    pub sets: Vec<String>,
    pub extra: Vec<String>,
    /// `--out` (default: `<tmp>/run`).
    pub out: Option<PathBuf>,
    /// A command the rig runs under (e.g. on a test host: [`TwoHosts::on_rig`]).
    pub wrapper: Vec<String>,
}

impl RigRun {
    pub fn new(scenario: &str, mode: &str) -> RigRun {
        RigRun {
            scenario: scenario.into(),
            mode: mode.into(),
            controller: None,
            sets: vec![],
            extra: vec![],
            out: None,
            wrapper: vec![],
        }
    }

    /// Run the rig under `prefix` (`prefix… rig run …`).
    pub fn wrapped(mut self, prefix: Vec<String>) -> Self {
        self.wrapper = prefix;
        self
    }

    /// Write the run into `dir` instead of `<tmp>/run`.
    pub fn out_dir(mut self, dir: &Path) -> Self {
        self.out = Some(dir.to_path_buf());
        self
    }

    pub fn controller(mut self, c: &str) -> Self {
        self.controller = Some(c.into());
        self
    }

    /// `--set KEY=VALUE`.
    pub fn set(mut self, kv: &str) -> Self {
        self.sets.push(kv.into());
        self
    }

    /// Any other arguments, e.g. `["--on-death", "halt"]`.
    pub fn arg(mut self, a: &str) -> Self {
        self.extra.push(a.into());
        self
    }

    /// Start `rig run … --out <tmp>/run --instance <unique> --quiet`;
    /// stdout and stderr go to files in the temporary folder.
    pub fn spawn(&self) -> RunningRig {
        require_binaries();
        let tmp = tempfile::Builder::new()
            .prefix("clutch-hil-e2e-")
            .tempdir()
            .expect("tempdir");
        let out = self.out.clone().unwrap_or_else(|| tmp.path().join("run"));
        let instance = InstanceId::new();
        let mut args: Vec<String> = vec![
            "run".into(),
            self.scenario.clone(),
            "--mode".into(),
            self.mode.clone(),
        ];
        args.extend([
            "--out".into(),
            out.display().to_string(),
            "--instance".into(),
            instance.to_string(),
            "--quiet".into(),
        ]);
        if let Some(c) = &self.controller {
            args.extend(["--controller".into(), c.clone()]);
        }
        for s in &self.sets {
            args.extend(["--set".into(), s.clone()]);
        }
        args.extend(self.extra.iter().cloned());
        let stdout = std::fs::File::create(tmp.path().join("rig.stdout")).expect("stdout file");
        let stderr = std::fs::File::create(tmp.path().join("rig.stderr")).expect("stderr file");
        let mut cmd = match self.wrapper.split_first() {
            Some((first, rest)) => {
                let mut c = Command::new(first);
                c.args(rest).arg(bin("rig"));
                c
            }
            None => Command::new(bin("rig")),
        };
        let child = cmd
            .args(&args)
            // Under `cargo test` these are set, and a rig that misses a
            // sibling binary would then start a nested cargo build: the
            // tests use the binaries that exist (see require_binaries).
            .env_remove("CARGO")
            .env_remove("CARGO_MANIFEST_DIR")
            .current_dir(tmp.path())
            .stdin(Stdio::null())
            .stdout(stdout)
            .stderr(stderr)
            .spawn()
            .expect("spawning rig");
        RunningRig {
            child,
            tmp,
            out,
            instance,
            args,
            started: Instant::now(),
        }
    }

    /// [`spawn`](Self::spawn) and [`wait`](RunningRig::wait).
    pub fn run(&self) -> RigOutput {
        self.spawn().wait()
    }
}

/// A started `rig run`.
pub struct RunningRig {
    child: std::process::Child,
    tmp: tempfile::TempDir,
    out: PathBuf,
    instance: InstanceId,
    args: Vec<String>,
    started: Instant,
}

impl RunningRig {
    /// The run folder (`--out`).
    pub fn out(&self) -> &Path {
        &self.out
    }

    /// Waits until `<out>/<name>` exists (e.g. `connect.json`) or the rig exits.
    pub fn wait_for_file(&mut self, name: &str, timeout: Duration) -> Option<PathBuf> {
        let path = self.out.join(name);
        let t0 = Instant::now();
        while t0.elapsed() < timeout {
            if path.is_file() {
                return Some(path);
            }
            if self.child.try_wait().ok().flatten().is_some() {
                return None;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        None
    }

    /// Wait for the rig (killing it after [`RIG_TIMEOUT`]) and read summary.json.
    pub fn wait(mut self) -> RigOutput {
        let status = loop {
            if let Some(st) = self.child.try_wait().expect("waiting for rig") {
                break st;
            }
            if self.started.elapsed() > RIG_TIMEOUT {
                let _ = self.child.kill();
                let _ = self.child.wait();
                let logs = logs_of(&self.out);
                panic!(
                    "rig {:?} did not finish within {} s; logs:\n{logs}",
                    self.args,
                    RIG_TIMEOUT.as_secs()
                );
            }
            std::thread::sleep(Duration::from_millis(20));
        };
        let wall = self.started.elapsed();
        let read = |f: &str| std::fs::read_to_string(self.tmp.path().join(f)).unwrap_or_default();
        let (stdout, stderr) = (read("rig.stdout"), read("rig.stderr"));
        let summary = std::fs::read_to_string(self.out.join("summary.json"))
            .ok()
            .and_then(|t| serde_json::from_str(&t).ok());
        RigOutput {
            tmp: self.tmp,
            out: self.out,
            instance: self.instance,
            args: self.args,
            status,
            stdout,
            stderr,
            summary,
            wall,
        }
    }
}

/// What one `rig run` left behind.
pub struct RigOutput {
    /// Keeps the folder alive as long as the output is.
    pub tmp: tempfile::TempDir,
    /// The run folder (`--out`).
    pub out: PathBuf,
    pub instance: InstanceId,
    pub args: Vec<String>,
    pub status: ExitStatus,
    pub stdout: String,
    pub stderr: String,
    /// summary.json, if it was written and parses.
    pub summary: Option<Value>,
    pub wall: Duration,
}

impl RigOutput {
    /// Panics with stderr and the process logs unless the rig exited 0 with
    /// outcome "completed".
    pub fn assert_completed(&self) -> &Self {
        let outcome = self
            .summary
            .as_ref()
            .and_then(|s| s["outcome"].as_str())
            .unwrap_or("<no summary.json>");
        assert!(
            self.status.success() && outcome == "completed",
            "rig {:?}: {} (outcome {outcome})\nstderr: {}\nfaults: {}\nlogs:\n{}",
            self.args,
            self.status,
            self.stderr.trim(),
            self.summary
                .as_ref()
                .map_or("-".into(), |s| s["faults"].to_string()),
            logs_of(&self.out)
        );
        self
    }

    /// The parsed summary.json (panics if there is none).
    pub fn summary(&self) -> &Value {
        self.summary.as_ref().unwrap_or_else(|| {
            panic!(
                "rig {:?}: no readable summary.json ({}); stderr: {}\nlogs:\n{}",
                self.args,
                self.status,
                self.stderr.trim(),
                logs_of(&self.out)
            )
        })
    }

    pub fn metrics(&self) -> &Value {
        &self.summary()["metrics"]
    }

    pub fn trace_path(&self) -> PathBuf {
        self.out.join("trace.rrd")
    }

    /// Keep the temporary folder (e.g. to look at a failure): set
    /// `CLUTCH_HIL_E2E_KEEP=1`. Returns the folder.
    pub fn keep_if_requested(self) -> Option<PathBuf> {
        if std::env::var_os("CLUTCH_HIL_E2E_KEEP").is_some() {
            Some(self.tmp.keep())
        } else {
            None
        }
    }
}

/// The process logs of a run folder, for failure messages.
pub fn logs_of(dir: &Path) -> String {
    let mut s = String::new();
    if let Ok(rd) = std::fs::read_dir(dir) {
        let mut paths: Vec<PathBuf> = rd
            .flatten()
            .map(|e| e.path())
            .filter(|p| p.extension().is_some_and(|x| x == "log"))
            .collect();
        paths.sort();
        for p in paths {
            let text = std::fs::read_to_string(&p).unwrap_or_default();
            if !text.trim().is_empty() {
                s += &format!(
                    "--- {}\n{}\n",
                    p.file_name().unwrap_or_default().to_string_lossy(),
                    text.trim_end()
                );
            }
        }
    }
    if s.is_empty() {
        s = "(no process logs)".into();
    }
    s
}

/// The test every process package has (`<package>/tests/cli.rs`): cargo
/// builds a package's binaries only for that package's own integration
/// tests, and the end-to-end tests here spawn them from the target dir, so
/// without it `cargo test --workspace` would test a stale binary
/// (`rigs/tests/architecture.rs` checks that each has one). `path`: the
/// package's `env!("CARGO_BIN_EXE_<name>")`.
pub fn assert_built_binary_refuses_an_unknown_flag(path: &str) {
    let (st, _, stderr) = run_binary(
        Path::new(path),
        &["--no-such-flag"],
        Duration::from_secs(30),
    );
    assert_eq!(st.code(), Some(2), "{path}: {st} (stderr: {stderr})");
}

/// Run a binary to completion with a timeout; returns (status, stdout, stderr).
pub fn run_binary(path: &Path, args: &[&str], timeout: Duration) -> (ExitStatus, String, String) {
    let tmp = tempfile::tempdir().expect("tempdir");
    let out = std::fs::File::create(tmp.path().join("stdout")).expect("stdout file");
    let err = std::fs::File::create(tmp.path().join("stderr")).expect("stderr file");
    let mut child = Command::new(path)
        .args(args)
        .env_remove("CARGO")
        .env_remove("CARGO_MANIFEST_DIR")
        .current_dir(tmp.path())
        .stdin(Stdio::null())
        .stdout(out)
        .stderr(err)
        .spawn()
        .unwrap_or_else(|e| panic!("spawning {}: {e}", path.display()));
    let t0 = Instant::now();
    let status = loop {
        if let Some(st) = child.try_wait().expect("try_wait") {
            break st;
        }
        if t0.elapsed() > timeout {
            let _ = child.kill();
            let _ = child.wait();
            panic!(
                "{} {args:?} did not exit within {} s",
                path.display(),
                timeout.as_secs()
            );
        }
        std::thread::sleep(Duration::from_millis(10));
    };
    let read = |f: &str| std::fs::read_to_string(tmp.path().join(f)).unwrap_or_default();
    (status, read("stdout"), read("stderr"))
}

/// `rig ARGS…` to completion (killed after [`RIG_TIMEOUT`]): (exit code,
/// stdout, stderr); -1 when killed by a signal.
pub fn rig(args: &[&str]) -> (i32, String, String) {
    rig_within(args, RIG_TIMEOUT)
}

/// [`rig`] with another timeout.
pub fn rig_within(args: &[&str], timeout: Duration) -> (i32, String, String) {
    let (st, out, err) = run_binary(&bin("rig"), args, timeout);
    (st.code().unwrap_or(-1), out, err)
}

/// Whether this process runs as root (mounting a file system, creating a
/// user). Tests that need it fail with a message instead of passing idly.
pub fn is_root() -> bool {
    // SAFETY: geteuid has no preconditions and cannot fail.
    unsafe { libc::geteuid() == 0 }
}

/// The repository root.
pub fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// Two test "hosts" on this machine (`scripts/netns-ecu.sh`): a rig host and
/// an ECU host, each its own network namespace, joined by a veth pair (rig
/// [`TwoHosts::RIG_ADDR`], ECU 10.77.0.2); the ECU host also has its own
/// mount namespace with a private /dev/shm and /tmp. Torn down on drop,
/// also when the test fails. Needs root.
pub struct TwoHosts {
    pub name: String,
}

impl TwoHosts {
    /// The rig host's address on the pair.
    pub const RIG_ADDR: &'static str = "10.77.0.1";

    /// Creates the pair, named `<tag><pid % 10^5>` (≤ 10 characters).
    pub fn new(tag: &str) -> TwoHosts {
        assert!(
            is_root(),
            "this test builds two hosts from network and mount namespaces: run it as root (CI does)"
        );
        let name = format!("{tag}{}", std::process::id() % 100_000);
        assert!(name.len() <= 10, "host pair name too long: {name}");
        let out = Command::new(Self::script())
            .args(["up", &name])
            .output()
            .expect("running scripts/netns-ecu.sh");
        assert!(
            out.status.success(),
            "scripts/netns-ecu.sh up {name}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        TwoHosts { name }
    }

    pub fn script() -> PathBuf {
        repo().join("scripts/netns-ecu.sh")
    }

    /// The prefix that runs a command on the rig host.
    pub fn on_rig(&self) -> Vec<String> {
        vec![
            Self::script().display().to_string(),
            "rig".into(),
            self.name.clone(),
        ]
    }

    /// A command on the ECU host.
    pub fn on_ecu(&self, program: &Path) -> Command {
        let mut c = Command::new(Self::script());
        c.args(["ecu", &self.name]).arg(program);
        c.env_remove("CARGO").env_remove("CARGO_MANIFEST_DIR");
        c
    }

    /// `tcp/<rig address>:<port>`.
    pub fn endpoint(&self, port: u16) -> String {
        format!("tcp/{}:{port}", Self::RIG_ADDR)
    }

    /// Unplug (false) or replug (true) the cable at the rig host's end.
    pub fn link(&self, up: bool) {
        let st = Command::new(Self::script())
            .args(["link", &self.name, if up { "up" } else { "down" }])
            .status()
            .expect("scripts/netns-ecu.sh link");
        assert!(
            st.success(),
            "scripts/netns-ecu.sh link {} failed",
            self.name
        );
    }

    /// A folder the ECU host can write and the test can read (not under
    /// /tmp, which is the ECU host's own): `target/<profile>/two-hosts/<name>-<what>`.
    pub fn shared_dir(&self, what: &str) -> PathBuf {
        let d = bin_dir()
            .join("two-hosts")
            .join(format!("{}-{what}", self.name));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).expect("creating the shared folder");
        d
    }
}

impl Drop for TwoHosts {
    fn drop(&mut self) {
        let _ = Command::new(Self::script())
            .args(["down", &self.name])
            .status();
    }
}

/// The C ECU of `examples/c-ecu/`, compiled once per test process against
/// the workspace's `libclutch_hil_client.a` (a dev-dependency of the tests).
pub fn c_ecu() -> &'static Path {
    static EXE: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    EXE.get_or_init(|| {
        // Built with this test as a dev-dependency (all its crate types, in
        // deps/), or by `cargo build -p clutch-hil-client` (uplifted).
        let lib = [bin_dir().join("deps"), bin_dir()]
            .iter()
            .map(|d| d.join("libclutch_hil_client.a"))
            .find(|l| l.is_file())
            .unwrap_or_else(|| {
                panic!(
                    "libclutch_hil_client.a not found in {}: build it with `cargo build --release -p clutch-hil-client` (same target dir)",
                    bin_dir().display()
                )
            });
        // Not under /tmp: a test ECU host (TwoHosts) has its own /tmp.
        let dir = bin_dir().join(format!("c-ecu-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let exe = dir.join("ecu");
        let cc = std::env::var("CC").unwrap_or_else(|_| "cc".into());
        // The same command as examples/c-ecu/build.sh.
        let out = Command::new(&cc)
            .args(["-std=c11", "-O2", "-Wall", "-Wextra", "-Werror", "-pedantic", "-I"])
            .arg(repo().join("bus/include"))
            .arg(repo().join("examples/c-ecu/ecu.c"))
            .arg(&lib)
            .args(["-lgcc_s", "-lutil", "-lrt", "-lpthread", "-lm", "-ldl", "-lc", "-o"])
            .arg(&exe)
            .output()
            .unwrap_or_else(|e| panic!("running the C compiler `{cc}`: {e} (install gcc; .ci/run does)"));
        assert!(
            out.status.success(),
            "{cc} failed on examples/c-ecu/ecu.c:\n{}",
            String::from_utf8_lossy(&out.stderr)
        );
        exe
    })
}

/// The venv's python with the iceoryx2 PyPI package
/// (`scripts/iceoryx2-python.sh`, installed on first use).
pub fn iceoryx2_python() -> &'static Path {
    static PY: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    PY.get_or_init(|| {
        let out = Command::new("bash")
            .arg(repo().join("scripts/iceoryx2-python.sh"))
            .output()
            .expect("running scripts/iceoryx2-python.sh");
        assert!(
            out.status.success(),
            "scripts/iceoryx2-python.sh failed:\n{}",
            String::from_utf8_lossy(&out.stderr)
        );
        PathBuf::from(String::from_utf8(out.stdout).unwrap().trim())
    })
}

/// The pinned `rerun` CLI (`scripts/rerun-cli.sh`, installed on first use):
/// the real viewer binary inside the venv, not the PyPI wrapper script (which
/// would leave its child behind when ended).
pub fn rerun_binary() -> &'static Path {
    static BIN: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    BIN.get_or_init(|| {
        let out = Command::new("bash")
            .arg(repo().join("scripts/rerun-cli.sh"))
            .output()
            .expect("running scripts/rerun-cli.sh");
        assert!(
            out.status.success(),
            "scripts/rerun-cli.sh failed:\n{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let wrapper = PathBuf::from(String::from_utf8(out.stdout).unwrap().trim());
        let venv = wrapper.parent().unwrap().parent().unwrap().to_path_buf();
        std::fs::read_dir(venv.join("lib"))
            .unwrap()
            .flatten()
            .map(|e| e.path().join("site-packages/rerun_sdk/rerun_cli/rerun"))
            .find(|p| p.is_file())
            .unwrap_or_else(|| panic!("no rerun_cli/rerun under {}", venv.display()))
    })
}

/// A free TCP port on loopback (the OS's pick).
pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// A headless Rerun gRPC server on loopback that saves what it gets
/// (`rerun --bind 127.0.0.1 --port P --save FILE`); killed on drop.
pub struct RerunServer {
    child: std::process::Child,
    pub port: u16,
}

impl RerunServer {
    pub fn start(save: &Path) -> RerunServer {
        let port = free_port();
        let log = std::fs::File::create(save.with_extension("log")).unwrap();
        let child = Command::new(rerun_binary())
            .args(["--bind", "127.0.0.1", "--port", &port.to_string(), "--save"])
            .arg(save)
            .env("CI", "1")
            .stdin(Stdio::null())
            .stdout(log.try_clone().unwrap())
            .stderr(log)
            .spawn()
            .expect("starting rerun");
        let t0 = Instant::now();
        while std::net::TcpStream::connect(("127.0.0.1", port)).is_err() {
            assert!(
                t0.elapsed() < Duration::from_secs(30),
                "rerun did not listen on {port}"
            );
            std::thread::sleep(Duration::from_millis(100));
        }
        RerunServer { child, port }
    }

    pub fn url(&self) -> String {
        format!("rerun+http://127.0.0.1:{}/proxy", self.port)
    }

    /// SIGTERM (the server finishes its file), then wait.
    pub fn stop(mut self) {
        // SAFETY: signalling our own unreaped child.
        unsafe { libc::kill(self.child.id() as i32, libc::SIGTERM) };
        let _ = self.child.wait();
    }

    /// SIGKILL: the viewer goes away without a word.
    pub fn kill(mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Drop for RerunServer {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Running processes whose command line contains `needle` (pid, command line).
pub fn processes_with(needle: &str) -> Vec<(u32, String)> {
    let mut out = Vec::new();
    for e in std::fs::read_dir("/proc").into_iter().flatten().flatten() {
        let Ok(pid) = e.file_name().to_string_lossy().parse::<u32>() else {
            continue;
        };
        let Ok(raw) = std::fs::read(e.path().join("cmdline")) else {
            continue;
        };
        let cmd = String::from_utf8_lossy(&raw).replace('\0', " ");
        if cmd.contains(needle) && pid != std::process::id() {
            out.push((pid, cmd));
        }
    }
    out
}

/// A network namespace with only loopback, for the browser; removed on drop.
pub struct LoopbackOnly(String);

impl LoopbackOnly {
    pub fn new(tag: &str) -> LoopbackOnly {
        assert!(
            is_root(),
            "this test gives the browser a network namespace of its own: run it as root (CI does)"
        );
        let name = format!("{tag}{}", std::process::id() % 100_000);
        let ok = |args: &[&str]| {
            let st = Command::new("ip").args(args).status().expect("running ip");
            assert!(st.success(), "ip {args:?} failed");
        };
        let _ = Command::new("ip")
            .args(["netns", "del", &name])
            .stderr(Stdio::null())
            .status();
        ok(&["netns", "add", &name]);
        ok(&["-n", &name, "link", "set", "lo", "up"]);
        LoopbackOnly(name)
    }

    pub fn command(&self, program: &Path) -> Command {
        let mut c = Command::new("ip");
        c.args(["netns", "exec", &self.0]).arg(program);
        c.env_remove("CARGO").env_remove("CARGO_MANIFEST_DIR");
        c
    }
}

impl Drop for LoopbackOnly {
    fn drop(&mut self) {
        let _ = Command::new("ip").args(["netns", "del", &self.0]).status();
    }
}

/// Pixels of a screenshot that are saturated colour (curves, legend dots),
/// in each cell of a `cols` × `rows` grid over `region` (x0, y0, x1, y1).
pub fn coloured_pixels(
    png_path: &Path,
    region: (usize, usize, usize, usize),
    cols: usize,
    rows: usize,
) -> Vec<usize> {
    let decoder = png::Decoder::new(std::fs::File::open(png_path).unwrap());
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap();
    let bpp = info.line_size / info.width as usize;
    assert!(bpp >= 3, "an RGB screenshot: {:?}", info.color_type);
    let (x0, y0, x1, y1) = region;
    let mut counts = vec![0; cols * rows];
    for y in y0..y1.min(info.height as usize) {
        for x in x0..x1.min(info.width as usize) {
            let p = &buf[y * info.line_size + x * bpp..][..3];
            let (hi, lo) = (*p.iter().max().unwrap(), *p.iter().min().unwrap());
            if hi - lo > 80 {
                let (c, r) = ((x - x0) * cols / (x1 - x0), (y - y0) * rows / (y1 - y0));
                counts[r * cols + c] += 1;
            }
        }
    }
    counts
}
