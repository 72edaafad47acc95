//! A Rerun viewer process the rig starts and ends: for `--live` without an
//! address, and for `rig view`.
//!
//! Native where a window can open (`DISPLAY` or `WAYLAND_DISPLAY` set and the
//! viewer comes up), else the web viewer served over HTTP (`rerun
//! --serve-web`), whose address is printed for a browser. The viewer is the
//! `rerun` executable: `RIG_RERUN` if set, else the first `rerun` on `PATH`
//! (`pip install rerun-sdk==0.36.3`, what `scripts/rerun-cli.sh` installs).
//! The PyPI `rerun` is a Python wrapper that runs the real binary as a child;
//! the rig starts that binary itself, so no grandchild can outlive it.
//!
//! No viewer outlives the rig: the process gets `PR_SET_PDEATHSIG` (ends if
//! the rig dies, even by SIGKILL), is in the rig's process group (Ctrl-C
//! ends both), and [`Viewer`]'s `Drop` ends it (SIGTERM, then SIGKILL).

use std::net::{SocketAddr, TcpListener, TcpStream};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{bail, Context as _};

/// The rerun-sdk version the rig writes (only adjacent minor versions read each other).
pub const RERUN_VERSION: &str = "0.36.3";

/// How long a starting viewer gets to open its gRPC port.
const START_TIMEOUT: Duration = Duration::from_secs(30);

/// How the viewer shows what it gets.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ui {
    /// A native window if one can open, else the web viewer.
    Auto,
    /// The web viewer, served over HTTP.
    Web,
}

/// What to start.
#[derive(Debug, Clone)]
pub struct Start {
    pub ui: Ui,
    /// Address the gRPC server (and the web viewer) listen on. Loopback by
    /// default; `0.0.0.0` for a browser on another machine.
    pub bind: String,
    /// A recording to open; none: wait for a live stream.
    pub file: Option<PathBuf>,
}

/// A running viewer (ended on drop).
#[derive(Debug)]
pub struct Viewer {
    child: Child,
    /// Where an SDK streams to: `rerun+http://HOST:PORT/proxy`.
    pub grpc_url: String,
    /// The page to open in a browser (web viewer only).
    pub web_url: Option<String>,
    log: PathBuf,
}

/// The `rerun` executable: `RIG_RERUN`, else `rerun` on `PATH`, resolved to
/// the real binary when it is the PyPI wrapper script.
pub fn find_rerun() -> anyhow::Result<PathBuf> {
    let named = match std::env::var_os("RIG_RERUN") {
        Some(p) => PathBuf::from(p),
        None => std::env::var_os("PATH")
            .iter()
            .flat_map(std::env::split_paths)
            .map(|d| d.join("rerun"))
            .find(|p| p.is_file())
            .with_context(|| {
                format!(
                    "no `rerun` on PATH (pip install rerun-sdk=={RERUN_VERSION}, or set RIG_RERUN); \
                     or give --live an address of a viewer already running"
                )
            })?,
    };
    Ok(real_binary(&named).unwrap_or(named))
}

/// The binary a PyPI `rerun` wrapper script runs:
/// `<venv>/lib/python3.*/site-packages/rerun_sdk/rerun_cli/rerun`.
fn real_binary(wrapper: &Path) -> Option<PathBuf> {
    let head = std::fs::read(wrapper).ok()?;
    if !head.starts_with(b"#!") || !String::from_utf8_lossy(&head).contains("rerun_cli") {
        return None;
    }
    let venv = wrapper
        .canonicalize()
        .ok()?
        .parent()?
        .parent()?
        .to_path_buf();
    std::fs::read_dir(venv.join("lib"))
        .ok()?
        .flatten()
        .map(|e| e.path().join("site-packages/rerun_sdk/rerun_cli/rerun"))
        .find(|p| p.is_file())
}

/// A free TCP port on `bind` (the OS's pick; free when this returns).
fn free_port(bind: &str) -> anyhow::Result<u16> {
    let l = TcpListener::bind((bind, 0)).with_context(|| format!("binding {bind}:0"))?;
    Ok(l.local_addr()?.port())
}

fn can_open_window() -> bool {
    ["DISPLAY", "WAYLAND_DISPLAY"]
        .iter()
        .any(|v| std::env::var_os(v).is_some_and(|s| !s.is_empty()))
}

/// `--live`: the address given (checked: bad input otherwise), or, for
/// `--live` without one (`Some("")`), `None` with `spawn` true.
pub fn live_arg(arg: Option<&str>) -> anyhow::Result<(Option<String>, bool)> {
    match arg {
        None => Ok((None, false)),
        Some("") => Ok((None, true)),
        Some(url) => {
            viewer::live::parse_url(url).map_err(|e| crate::error::bad(format!("--live: {e}")))?;
            Ok((Some(url.to_owned()), false))
        }
    }
}

impl Viewer {
    /// `--live` without an address: a viewer of the rig's own on loopback
    /// (a window, else the web viewer), its banner printed on stderr.
    pub fn start_for_live() -> anyhow::Result<Viewer> {
        let v = Self::start(&Start {
            ui: Ui::Auto,
            bind: "127.0.0.1".into(),
            file: None,
        })?;
        eprintln!("{}", v.banner());
        Ok(v)
    }

    /// Starts the viewer and waits until its gRPC port accepts connections.
    pub fn start(s: &Start) -> anyhow::Result<Viewer> {
        let bin = find_rerun()?;
        if s.ui == Ui::Auto && can_open_window() {
            match Self::spawn(&bin, s, false) {
                Ok(v) => return Ok(v),
                Err(e) => eprintln!(
                    "rig: the native viewer did not start ({e:#}); serving the web viewer"
                ),
            }
        }
        Self::spawn(&bin, s, true)
    }

    fn spawn(bin: &Path, s: &Start, web: bool) -> anyhow::Result<Viewer> {
        let port = free_port(&s.bind)?;
        let mut args: Vec<String> = vec![
            "--bind".into(),
            s.bind.clone(),
            "--port".into(),
            port.to_string(),
        ];
        let web_port = if web {
            let w = free_port(&s.bind)?;
            args.extend([
                "--serve-web".into(),
                "--web-viewer-port".into(),
                w.to_string(),
            ]);
            Some(w)
        } else {
            args.push("--expect-data-soon".into());
            None
        };
        if let Some(f) = &s.file {
            args.push(f.display().to_string());
        }
        let log =
            std::env::temp_dir().join(format!("rig-viewer-{}-{port}.log", std::process::id()));
        let out =
            std::fs::File::create(&log).with_context(|| format!("creating {}", log.display()))?;
        let mut cmd = Command::new(bin);
        cmd.args(&args)
            .env("CI", "1") // no analytics, no first-run notice
            .stdin(Stdio::null())
            .stdout(out.try_clone()?)
            .stderr(out);
        // SAFETY: prctl is async-signal-safe; nothing else runs between fork and exec.
        unsafe {
            use std::os::unix::process::CommandExt as _;
            cmd.pre_exec(|| {
                if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
                Ok(())
            });
        }
        let child = cmd
            .spawn()
            .with_context(|| format!("starting {}", bin.display()))?;
        let host = if s.bind == "0.0.0.0" || s.bind == "::" {
            "127.0.0.1"
        } else {
            s.bind.as_str()
        };
        let grpc_url = format!("rerun+http://{host}:{port}/proxy");
        let web_url =
            web_port.map(|w| format!("http://{host}:{w}/?url={}", encode_query(&grpc_url)));
        let mut v = Viewer {
            child,
            grpc_url,
            web_url,
            log,
        };
        v.wait_ready(host, port)?;
        Ok(v)
    }

    fn wait_ready(&mut self, host: &str, port: u16) -> anyhow::Result<()> {
        let addr: SocketAddr = format!("{host}:{port}")
            .parse()
            .or_else(|_| format!("127.0.0.1:{port}").parse())
            .context("the viewer's address")?;
        let t0 = Instant::now();
        loop {
            if let Some(st) = self.child.try_wait()? {
                bail!(
                    "the viewer exited ({st}) before listening; its log:\n{}",
                    self.log_tail()
                );
            }
            if TcpStream::connect_timeout(&addr, Duration::from_millis(200)).is_ok() {
                return Ok(());
            }
            if t0.elapsed() > START_TIMEOUT {
                bail!(
                    "the viewer did not listen on {addr} within {START_TIMEOUT:?}; its log:\n{}",
                    self.log_tail()
                );
            }
            std::thread::sleep(Duration::from_millis(100));
        }
    }

    fn log_tail(&self) -> String {
        let text = std::fs::read_to_string(&self.log).unwrap_or_default();
        let lines: Vec<&str> = text.lines().collect();
        lines[lines.len().saturating_sub(12)..].join("\n")
    }

    /// The process id (tests look for leftovers by it).
    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// Whether the viewer is still running.
    pub fn running(&mut self) -> bool {
        matches!(self.child.try_wait(), Ok(None))
    }

    /// One line saying where to look.
    pub fn banner(&self) -> String {
        match &self.web_url {
            Some(w) => format!("rig: web viewer at {w}"),
            None => format!("rig: viewer open (streams to {})", self.grpc_url),
        }
    }

    /// Waits until the viewer exits (its window closed) or the rig is asked
    /// to stop (Ctrl-C, SIGTERM), then ends it.
    pub fn wait(mut self) {
        while self.running() && !hil_bus::shutdown::requested() {
            std::thread::sleep(Duration::from_millis(100));
        }
    }

    /// After a run: with a terminal, keeps the viewer until Enter (or it is
    /// closed); without one, ends it now. Ends it in every case.
    pub fn keep_until_enter(mut self) {
        use std::io::IsTerminal as _;
        if !std::io::stdin().is_terminal() || !self.running() {
            return;
        }
        eprintln!("rig: the viewer stays open; press Enter to close it");
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            let mut line = String::new();
            let _ = std::io::stdin().read_line(&mut line);
            let _ = tx.send(());
        });
        while self.running() && rx.recv_timeout(Duration::from_millis(200)).is_err() {
            if hil_bus::shutdown::requested() {
                break;
            }
        }
    }
}

impl Drop for Viewer {
    fn drop(&mut self) {
        let pid = self.child.id() as libc::pid_t;
        if matches!(self.child.try_wait(), Ok(None)) {
            // SAFETY: signalling our own child, which has not been reaped.
            unsafe { libc::kill(pid, libc::SIGTERM) };
            let t0 = Instant::now();
            while matches!(self.child.try_wait(), Ok(None)) && t0.elapsed() < Duration::from_secs(5)
            {
                std::thread::sleep(Duration::from_millis(50));
            }
            let _ = self.child.kill();
        }
        let _ = self.child.wait();
        let _ = std::fs::remove_file(&self.log);
    }
}

/// Percent-encodes a URL for a query parameter (RFC 3986 unreserved kept).
fn encode_query(s: &str) -> String {
    s.bytes()
        .map(|b| match b {
            b'A'..=b'Z' | b'a'..=b'z' | b'0'..=b'9' | b'-' | b'.' | b'_' | b'~' => {
                (b as char).to_string()
            }
            _ => format!("%{b:02X}"),
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_web_address_carries_the_grpc_url_encoded() {
        assert_eq!(
            encode_query("rerun+http://127.0.0.1:9876/proxy"),
            "rerun%2Bhttp%3A%2F%2F127.0.0.1%3A9876%2Fproxy"
        );
    }

    #[test]
    fn the_pypi_wrapper_resolves_to_the_binary_it_runs() {
        let d = tempfile::tempdir().unwrap();
        let bin = d.path().join("bin");
        let real = d
            .path()
            .join("lib/python3.11/site-packages/rerun_sdk/rerun_cli");
        std::fs::create_dir_all(&bin).unwrap();
        std::fs::create_dir_all(&real).unwrap();
        std::fs::write(real.join("rerun"), b"\x7fELF").unwrap();
        let wrapper = bin.join("rerun");
        std::fs::write(
            &wrapper,
            "#!/usr/bin/python\nfrom rerun_cli.__main__ import main\n",
        )
        .unwrap();
        assert_eq!(
            real_binary(&wrapper).unwrap(),
            real.join("rerun").canonicalize().unwrap()
        );
        // A binary is its own.
        assert_eq!(real_binary(&real.join("rerun")), None);
    }
}
