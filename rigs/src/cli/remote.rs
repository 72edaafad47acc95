//! `rig remote`: the ECU host's side of a run whose rig is on another host
//! (`rig run … --remote-listen tcp/ADDR:PORT` there). Presents the run's
//! session, offers the rig's services on this host's own iceoryx2, writes
//! `DIR/connect.json` for any ECU that attaches locally, optionally runs the
//! rig's own ECU (`--ecu`), and bridges until the run is over.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Duration;

use clap::Args;
use hil_remote::ecu_side::{self, EcuConnect};
use hil_remote::stats::SideStats;

use rig_run::error::bad;
use rig_run::orchestrate::Proc;
use rig_run::summary::Process;

#[derive(Args, Debug, Clone)]
pub struct RemoteArgs {
    /// The rig's address, as it was started with `--remote-listen`: tcp/ADDR:PORT.
    #[arg(long, value_name = "tcp/ADDR:PORT")]
    pub connect: String,
    /// The run's session id (the rig prints it with the command to run here).
    #[arg(long)]
    pub session: u64,
    /// Folder for this host's connect.json and run.json (what an ECU here reads).
    #[arg(long)]
    pub out: PathBuf,
    /// Also run the rig's own ECU (controller-rt) here: the scenario's
    /// controller, or the one named.
    #[arg(long, value_name = "CONTROLLER", num_args = 0..=1, default_missing_value = "")]
    pub ecu: Option<String>,
    /// Answer `rig bench --remote`: echo every sensor sample at once (the
    /// bridge's round trip), instead of an ECU.
    #[arg(long, conflicts_with = "ecu")]
    pub echo: bool,
    /// iceoryx2 instance of the services on this host.
    #[arg(long, default_value = "remote")]
    pub instance: String,
    /// How long to look for the rig [s].
    #[arg(
        long,
        value_name = "S",
        default_value_t = 10.0,
        allow_negative_numbers = true
    )]
    pub connect_timeout: f64,
    /// A zenoh config file (JSON5): TLS, authentication.
    #[arg(long, value_name = "FILE")]
    pub zenoh_config: Option<PathBuf>,
    /// How often, once the ECU's output is due, the realtime bridge looks for it [µs].
    #[arg(long, value_name = "US", default_value_t = 20)]
    pub poll_us: u64,
    /// Present this bus ABI version instead of this build's (tests of the refusal).
    #[arg(long, hide = true)]
    pub present_abi: Option<u32>,
}

/// What this host keeps of its bridge between lives (`DIR/remote.json`).
#[derive(Debug, serde::Serialize, serde::Deserialize)]
struct Lives {
    session: u64,
    life: u32,
    #[serde(default)]
    stats: Option<SideStats>,
}

impl RemoteArgs {
    fn validated(&self) -> anyhow::Result<(EcuConnect, Duration)> {
        let endpoint: hil_remote::Endpoint = self
            .connect
            .parse()
            .map_err(|e| bad(format!("--connect {e}")))?;
        if !(self.connect_timeout.is_finite() && self.connect_timeout > 0.0) {
            return Err(bad(format!(
                "--connect-timeout: must be a finite number of seconds > 0, got {}",
                self.connect_timeout
            )));
        }
        if !(10..=10_000).contains(&self.poll_us) {
            return Err(bad(format!(
                "--poll-us: must be 10..=10000, got {}",
                self.poll_us
            )));
        }
        hil_bus::services::validate_instance_id(&self.instance)
            .map_err(|e| bad(format!("--instance: {e}")))?;
        if let Some(c) = self.ecu.as_deref().filter(|c| !c.is_empty()) {
            if controller_rt::resolve_controller(c).is_none() {
                return Err(bad(format!(
                    "--ecu {c}: unknown controller (see `rig list`)"
                )));
            }
        }
        let host = std::fs::read_to_string("/proc/sys/kernel/hostname")
            .map(|h| h.trim().to_string())
            .unwrap_or_else(|_| "?".into());
        Ok((
            EcuConnect {
                endpoint,
                zenoh_config: self.zenoh_config.clone(),
                session: self.session,
                abi_version: self.present_abi.unwrap_or(hil_core::msg::ABI_VERSION),
                peer: format!("rig remote {} on {host}", env!("CARGO_PKG_VERSION")),
                timeout: Duration::from_secs_f64(self.connect_timeout),
            },
            Duration::from_micros(self.poll_us),
        ))
    }
}

pub fn remote(mut a: RemoteArgs) -> anyhow::Result<ExitCode> {
    let (connect, poll) = a.validated()?;
    // connect.json names run.json by path: absolute, so an ECU started
    // from any folder finds it.
    a.out =
        std::path::absolute(&a.out).map_err(|e| bad(format!("--out {}: {e}", a.out.display())))?;
    let _ = hil_bus::shutdown::install();
    std::fs::create_dir_all(&a.out).map_err(|e| bad(format!("--out {}: {e}", a.out.display())))?;
    let lock = rig_run::orchestrate::lock_instance(Some(&a.instance))?;
    let cfg = hil_bus::services::instance_config(&lock.id).map_err(|e| anyhow::anyhow!("{e}"))?;
    let _ = hil_bus::services::cleanup_stale(&cfg);
    eprintln!("rig remote: looking for the rig at {} …", connect.endpoint);
    let connected = ecu_side::connect(&connect)?;
    let w = connected.welcome().clone();
    let clock = connected.clock();
    check_answers(&w.mode, a.echo, &connect.endpoint.to_string())?;
    let life = previous_life(&a.out, a.session) + 1;
    write_lives(&a.out, a.session, life, None)?;
    // The run as the rig resolved it, verbatim (controller "external").
    let run_json = a.out.join("run.json");
    hil_bus::files::write_atomic(&run_json, w.run_json.as_bytes())?;
    let bridge = connected.serve(&lock.id, poll, life, w.bridge_rt_priority)?;
    let connect_json = write_connect_json(&cfg, &lock.id, a.session, &w, &run_json, &a.out)?;
    eprintln!(
        "rig remote: the rig at {} accepted session {} ({}, bridge life {life}); clock offset {:+.1} µs (± {:.1} µs); ECU services on instance {}: connect with {}",
        connect.endpoint,
        a.session,
        w.mode,
        clock.offset_ns as f64 * 1e-3,
        clock.rtt_ns as f64 * 0.5e-3,
        lock.id,
        connect_json.display()
    );
    let mut ecu = match &a.ecu {
        None => None,
        Some(name) => Some(spawn_ecu(&a, &w, name, &lock.id)?),
    };
    let echo = a.echo.then(|| {
        let (instance, session) = (lock.id.clone(), a.session);
        std::thread::spawn(move || {
            hil_remote::echo::echo(
                &instance,
                session,
                Duration::from_micros(10),
                std::time::Instant::now() + Duration::from_secs(3600),
            )
        })
    });
    let result = bridge.run(|| {
        ecu.as_mut()
            .is_some_and(|p| p.poll().is_some() || !p.running())
            || echo.as_ref().is_some_and(|t| t.is_finished())
    });
    if let Some(t) = echo {
        let n = t
            .join()
            .map_err(|_| anyhow::anyhow!("the echo thread panicked"))??;
        eprintln!("rig remote: echoed {n} samples");
    }
    if let Some(p) = ecu.as_mut() {
        p.finish(Duration::from_secs(3));
    }
    let stats = result?;
    write_lives(&a.out, a.session, life, Some(&stats))?;
    let sum = |m: &std::collections::BTreeMap<String, u64>| m.values().sum::<u64>();
    eprintln!(
        "rig remote: done: {} items delivered here, {} sent to the rig, {} batches refused; bridge CPU {:.3} s",
        sum(&stats.delivered),
        sum(&stats.sent),
        stats.refused_batches,
        stats.cpu_s
    );
    match ecu.as_ref().and_then(|p| p.exit) {
        Some(st) if !st.success() => {
            anyhow::bail!(
                "controller-rt on this host: {} (see {})",
                rig_run::orchestrate::describe(&st),
                a.out.join("controller-rt.log").display()
            )
        }
        _ => Ok(ExitCode::SUCCESS),
    }
}

/// `--echo` answers a bench and only a bench; a run wants an ECU.
fn check_answers(mode: &str, echo: bool, endpoint: &str) -> anyhow::Result<()> {
    match (mode == "echo", echo) {
        (true, false) => anyhow::bail!(
            "the rig at {} is `rig bench --remote`: answer it with --echo",
            endpoint
        ),
        (false, true) => anyhow::bail!(
            "the rig at {} runs a {} run, not `rig bench --remote`: --echo answers only a bench",
            endpoint,
            mode
        ),
        _ => {}
    }
    Ok(())
}

/// `connect.json` for the ECU on this host: the rig's run, served here.
fn write_connect_json(
    cfg: &iceoryx2::config::Config,
    lock_id: &str,
    session: u64,
    w: &hil_remote::hello::Welcome,
    run_json: &std::path::Path,
    out: &std::path::Path,
) -> anyhow::Result<std::path::PathBuf> {
    let info = hil_bus::connect::connect_info(
        cfg,
        lock_id,
        session,
        &w.mode,
        run_json,
        &[hil_core::topology::TaskId::Controller],
        w.connect_timeout_s,
        w.controller_period_ns,
    );
    let connect_json = out.join("connect.json");
    hil_bus::files::write_atomic(
        &connect_json,
        (serde_json::to_string_pretty(&info)? + "\n").as_bytes(),
    )?;
    Ok(connect_json)
}

/// The rig's ECU on this host, from the run as the rig resolved it, with
/// the scenario's controller (or `name`) in place of `external`.
fn spawn_ecu(
    a: &RemoteArgs,
    w: &hil_remote::hello::Welcome,
    name: &str,
    instance: &str,
) -> anyhow::Result<Proc> {
    let controller = if name.is_empty() {
        w.scenario_controller.as_str()
    } else {
        name
    };
    let mut run: serde_json::Value = serde_json::from_str(&w.run_json)
        .map_err(|e| anyhow::anyhow!("the rig's run.json: {e}"))?;
    run["controller"] = controller.into();
    let spec = a.out.join("ecu-run.json");
    hil_bus::files::write_atomic(&spec, serde_json::to_string_pretty(&run)?.as_bytes())?;
    let args = vec![
        "--instance".into(),
        instance.into(),
        "--session".into(),
        a.session.to_string(),
        "--mode".into(),
        w.mode.clone(),
        "--spec".into(),
        spec.display().to_string(),
    ];
    eprintln!("rig remote: running controller-rt ({controller}) here");
    Proc::spawn(Process::Controller, args, &a.out)
}

fn previous_life(dir: &Path, session: u64) -> u32 {
    std::fs::read_to_string(dir.join("remote.json"))
        .ok()
        .and_then(|t| serde_json::from_str::<Lives>(&t).ok())
        .filter(|l| l.session == session)
        .map_or(0, |l| l.life)
}

fn write_lives(
    dir: &Path,
    session: u64,
    life: u32,
    stats: Option<&SideStats>,
) -> anyhow::Result<()> {
    let l = Lives {
        session,
        life,
        stats: stats.cloned(),
    };
    hil_bus::files::write_atomic(
        &dir.join("remote.json"),
        (serde_json::to_string_pretty(&l)? + "\n").as_bytes(),
    )?;
    Ok(())
}
