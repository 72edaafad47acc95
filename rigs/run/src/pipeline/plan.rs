//! What a run is asked ([`RunPlan`], plain values) and the run made ready
//! from it ([`prepare`]): bad input is refused here, before anything runs,
//! in every mode.

use std::path::{Path, PathBuf};

use crate::error::bad;
use crate::expect::{Expectations, TestOptions};
use crate::external::Role;
use crate::orchestrate::RunOptions;
use crate::spec::{Mode, RunSpec};
use crate::summary::RtDecision;

/// `rig run`'s request as plain values: the command line's `RunArgs`, or a
/// test case's (`rig test`). [`RunPlan::new`] gives the command line's
/// defaults.
#[derive(Debug, Clone)]
pub struct RunPlan {
    /// Built-in scenario name or path to a scenario TOML file.
    pub scenario: String,
    /// Controller (default: the scenario's, else gain-scheduled).
    pub controller: Option<String>,
    pub mode: Mode,
    /// Output folder (default: runs/<scenario>-<controller>-<time>/).
    pub out: Option<PathBuf>,
    /// KEY=VALUE overrides.
    pub sets: Vec<String>,
    pub csv: bool,
    pub plots: bool,
    pub mdf4: bool,
    /// iceoryx2 instance id (namespace) of this rig (realtime/lockstep).
    pub instance: Option<String>,
    /// "continue" or "halt" when a process dies.
    pub on_death: String,
    /// PROCESS@T_S: SIGKILL that process at that simulated time.
    pub kill: Option<String>,
    /// Restart the killed process after this many seconds.
    pub restart_after: Option<f64>,
    pub quiet: bool,
    /// Processes an external program takes over (controller, actuator).
    pub external: Vec<String>,
    /// How long to wait for the external process's ports [s].
    pub connect_timeout: f64,
    /// Realtime: no RT layout even where permitted.
    pub no_rt: bool,
    /// Serve the ECU's services on this address (`tcp/ADDR:PORT`).
    pub remote_listen: Option<String>,
    pub zenoh_config: Option<PathBuf>,
    /// The realtime bridge's poll interval [µs].
    pub remote_poll_us: u64,
    /// Stream to a Rerun viewer at this URL; `Some("")`: one the rig starts.
    pub live: Option<String>,
}

impl RunPlan {
    /// `scenario` in `mode` with the command line's defaults.
    pub fn new(scenario: impl Into<String>, mode: Mode) -> RunPlan {
        RunPlan {
            scenario: scenario.into(),
            controller: None,
            mode,
            out: None,
            sets: Vec::new(),
            csv: false,
            plots: false,
            mdf4: false,
            instance: None,
            on_death: "continue".into(),
            kill: None,
            restart_after: None,
            quiet: false,
            external: Vec::new(),
            connect_timeout: 30.0,
            no_rt: false,
            remote_listen: None,
            zenoh_config: None,
            remote_poll_us: 50,
            live: None,
        }
    }

    /// The validated options of a realtime/lockstep run (bad input is
    /// rejected here, before anything runs, in every mode).
    pub fn options(&self) -> anyhow::Result<RunOptions> {
        RunOptions {
            mode: self.mode,
            instance: self.instance.clone(),
            on_death: self.on_death.parse()?,
            kill: self.kill.as_deref().map(str::parse).transpose()?,
            restart_after_s: self.restart_after,
            quiet: self.quiet,
            external: self.external_roles()?,
            connect_timeout_s: self.connect_timeout,
            start_notice: None,
            remote: self
                .remote_listen
                .as_deref()
                .map(|ep| -> anyhow::Result<_> {
                    Ok(crate::orchestrate::RemoteListen {
                        endpoint: ep
                            .parse()
                            .map_err(|e| bad(format!("--remote-listen {e}")))?,
                        zenoh_config: self.zenoh_config.clone(),
                        // Set from the resolved spec by `prepare`.
                        scenario_controller: String::new(),
                        poll_us: self.remote_poll_us,
                    })
                })
                .transpose()?,
            // Without an address the viewer is started by `prepare`, after every other check.
            live: crate::rerun_viewer::live_arg(self.live.as_deref())?.0,
        }
        .validated()
    }

    /// `--external`, plus the controller when it is served remotely.
    fn external_roles(&self) -> anyhow::Result<Vec<Role>> {
        let mut roles = crate::external::parse(&self.external)?;
        if self.remote_listen.is_some() && !roles.contains(&Role::Controller) {
            roles.push(Role::Controller);
        }
        Ok(roles)
    }
}

/// A run ready to execute.
pub struct Prepared {
    /// The resolved spec (external roles marked, the RT default applied).
    pub spec: RunSpec,
    /// The scenario's `[expect]` and `[test]` tables, if it has them.
    pub tables: Option<(Expectations, TestOptions)>,
    pub opts: RunOptions,
    /// The run folder (made).
    pub dir: PathBuf,
    /// What the RT default decided (realtime only).
    pub rt_default: Option<RtDecision>,
    /// `--live` without an address: the viewer the rig started, kept open
    /// until the user is done with it, ended on every path.
    pub live_viewer: Option<crate::rerun_viewer::Viewer>,
}

impl Prepared {
    /// The output steps `plan` asks for, in the order they run.
    pub fn outputs(&self, plan: &RunPlan) -> Vec<Output> {
        let mut steps = vec![Output::SummaryJson];
        if plan.mdf4 {
            steps.push(Output::Mdf4);
        }
        if plan.csv {
            steps.push(Output::Csv);
        }
        if plan.plots {
            steps.push(Output::Figure);
        }
        if !plan.quiet {
            steps.push(Output::PrintSummary);
        }
        if self.tables.is_some() {
            steps.push(Output::Assessments { print: !plan.quiet });
        }
        steps
    }
}

/// Resolve and check everything `plan` asks before anything runs; then
/// make the run folder and, for `--live` without an address, start the
/// viewer.
pub fn prepare(plan: &RunPlan) -> anyhow::Result<Prepared> {
    let (mut spec, tables) =
        crate::expect::resolve_tables(&plan.scenario, plan.controller.as_deref(), &plan.sets)?;
    let mut opts = plan.options()?;
    if let Some(r) = opts.remote.as_mut() {
        r.scenario_controller = spec.controller.clone();
    }
    if !opts.external.is_empty() {
        crate::external::mark_spec(&mut spec, &opts.external, opts.connect_timeout_s);
    }
    // RT priority by default where permitted (realtime only: the other modes
    // do not depend on timing).
    let rt_default = (plan.mode == Mode::Realtime).then(|| {
        // The loop binaries take the priority (the logger never does).
        let bins: Vec<PathBuf> = hil_core::tasks::binaries()
            .filter_map(|b| crate::orchestrate::sibling(b).ok())
            .collect();
        let mut d =
            crate::rt_permission::apply(&mut spec, plan.no_rt, &crate::rt_permission::probe(&bins));
        // `placement = "quiet-cpu"`: the loops off the CPUs the devices interrupt.
        let (interrupts, allowed) = crate::cpu_placement::probe();
        d.cpus = crate::cpu_placement::apply(&mut spec.timing, &interrupts, &allowed);
        d
    });
    if let Some(line) = rt_default.as_ref().and_then(|d| d.refused.as_ref()) {
        if !plan.quiet {
            eprintln!("{line}");
        }
    }
    if plan.mode == Mode::Realtime && !plan.quiet {
        // Also in summary.json rt.warnings.
        for w in crate::host_noise::warnings(Path::new("/sys")) {
            eprintln!("rig: warning: {w}");
        }
    }
    let dir = super::out_dir(&plan.out, &format!("{}-{}", spec.scenario, spec.controller))?;
    let live_viewer = match crate::rerun_viewer::live_arg(plan.live.as_deref())? {
        (_, true) => {
            let v = crate::rerun_viewer::Viewer::start_for_live()?;
            opts.live = Some(v.grpc_url.clone());
            Some(v)
        }
        _ => None,
    };
    Ok(Prepared {
        spec,
        tables,
        opts,
        dir,
        rt_default,
        live_viewer,
    })
}

/// One step after a run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Output {
    /// `summary.json`.
    SummaryJson,
    /// `trace.mf4` (ASAM MDF 4), from the run folder's trace.rrd.
    Mdf4,
    /// The CSV files.
    Csv,
    /// `figure.png`: the run against the same scenario without control.
    Figure,
    /// The human summary on stdout.
    PrintSummary,
    /// The scenario's signal assessments, baseline and timing validity,
    /// judged on what the run recorded (`assess.json`); printed unless quiet.
    Assessments { print: bool },
}
