//! `rig paper`: the paper's section 4 (and the §5 comparison) reproduced in
//! one command, judged on metrics that say what they measure, and written
//! as a report a reader opens: `paper.md` with PNG figures beside it, and
//! `paper.json` (the claims and tables).
//!
//! Table 4 runs on both ECUs — the paper's as written (`controller.ecu =
//! "paper"`: the reproduction) and the rig's (the default, with its
//! activation window, hand-back and floor) — in the chosen mode; the
//! studies of the open parameters run in-process (deterministic, seconds).

pub mod markdown;
pub mod simplified;
pub mod studies;

use std::path::PathBuf;
use std::process::ExitCode;

use rig_run::spec::Mode;
use rig_run::trace::RunTrace;
use studies::{Base, EcuChoice, Table4Runs};

/// What `rig paper` was asked (the command line's flags, `cli/paper.rs`).
#[derive(Debug, Clone)]
pub struct PaperRequest {
    /// Output folder (`None`: runs/paper-<scenario>-<UTC time>/).
    pub out: Option<PathBuf>,
    /// Mode of the Table 4 runs (not inprocess: also in process, and the
    /// differences are shown).
    pub mode: Mode,
    pub scenario: String,
    /// KEY=VALUE overrides of every run.
    pub sets: Vec<String>,
}

/// Everything the report shows.
pub struct Paper {
    pub scenario: String,
    pub mode: Mode,
    /// Table 4 in `mode`, paper's ECU then the rig's.
    pub table4: Vec<Table4Runs>,
    /// The same in-process when `mode` is not inprocess.
    pub table4_inprocess: Option<Vec<Table4Runs>>,
    pub additions: Vec<studies::AdditionsRow>,
    pub mu_k: Vec<studies::MuKRow>,
    pub speeds: Vec<studies::SpeedRow>,
    /// The chatter sweep on eq. 36's μ_stick, then μ_slip.
    pub stability: Vec<studies::Stability>,
    /// §3.6's "stable for any K" on those sweeps.
    pub stability_claim: rig_run::claims::Claim,
    pub schedule: Vec<studies::ScheduleRow>,
    /// Why pulse wears, per ECU.
    pub pulse: Vec<studies::PulseWhy>,
    pub simplified: Vec<simplified::SlipRun>,
    /// The K sweep of fig. 20 on the paper's ECU: (K, trace, analysis).
    pub k_sweep: Vec<(f64, RunTrace, rig_run::metrics::Analysis)>,
    /// Figure files written (relative to the report), with captions.
    pub figures: Vec<(String, String)>,
}

/// Table 4 on one ECU in `mode` (runs under `dir` for real processes).
fn table4(
    base: &Base,
    ecu: EcuChoice,
    mode: Mode,
    dir: &std::path::Path,
) -> anyhow::Result<Table4Runs> {
    let names = studies::table4_controllers();
    let specs: Vec<rig_run::spec::RunSpec> = names
        .iter()
        .map(|c| base.spec(c, ecu, &[]))
        .collect::<Result<_, _>>()?;
    let sub = dir.join(match ecu {
        EcuChoice::Paper => "runs-paper-ecu",
        EcuChoice::Rig => "runs-rig-ecu",
    });
    let results = rig_run::pipeline::run_many(&specs, mode, &sub)?;
    let rows: Vec<(String, RunTrace, rig_run::metrics::Analysis)> = names
        .into_iter()
        .zip(results)
        .map(|(n, (t, a))| (n, t, a))
        .collect();
    let analyses: Vec<(String, &rig_run::metrics::Analysis)> =
        rows.iter().map(|(n, _, a)| (n.clone(), a)).collect();
    let claims = rig_run::claims::evaluate(&base.scenario, &base.sets(ecu, &[]), &analyses)?;
    Ok(Table4Runs { ecu, rows, claims })
}

/// Run everything the report needs.
pub fn measure(base: &Base, mode: Mode, dir: &std::path::Path) -> anyhow::Result<Paper> {
    let table4_in = |m: Mode| -> anyhow::Result<Vec<Table4Runs>> {
        EcuChoice::BOTH
            .iter()
            .map(|&e| table4(base, e, m, dir))
            .collect()
    };
    let t4 = table4_in(mode)?;
    let t4_ip = if mode == Mode::Inprocess {
        None
    } else {
        Some(table4_in(Mode::Inprocess)?)
    };
    let reference = t4_ip.as_ref().unwrap_or(&t4);
    let (paper, rig) = (&reference[0], &reference[1]);
    let additions = studies::additions(base, paper, rig)?;
    let event_s = rig
        .metrics("none")
        .and_then(|m| m.event_time_s)
        .unwrap_or(6.0);
    let k_specs: Vec<rig_run::spec::RunSpec> = rig_run::claims::K_SWEEP
        .iter()
        .map(|k| {
            base.spec(
                "linear",
                EcuChoice::Paper,
                &[format!("controller.gain={k}")],
            )
        })
        .collect::<Result<_, _>>()?;
    let k_runs = rig_run::pipeline::run_many(&k_specs, Mode::Inprocess, dir)?;
    let stability: Vec<studies::Stability> = ["stick", "slip"]
        .into_iter()
        .map(|mu| studies::stability(base, EcuChoice::Paper, mu))
        .collect::<anyhow::Result<_>>()?;
    Ok(Paper {
        stability_claim: studies::stability_claim(&stability),
        stability,
        scenario: base.scenario.clone(),
        mode,
        additions,
        mu_k: studies::mu_k(base)?,
        speeds: studies::speeds(base)?,
        schedule: studies::schedule_readings(base, EcuChoice::Paper, event_s)?,
        pulse: [paper, rig]
            .into_iter()
            .map(|t| studies::pulse_why(base, t))
            .filter_map(Result::transpose)
            .collect::<anyhow::Result<_>>()?,
        simplified: simplified::study()?,
        k_sweep: rig_run::claims::K_SWEEP
            .iter()
            .copied()
            .zip(k_runs)
            .map(|(k, (t, a))| (k, t, a))
            .collect(),
        table4: t4,
        table4_inprocess: t4_ip,
        figures: Vec::new(),
    })
}

/// The paper's figures: each controller against `none` on both ECUs
/// (figs. 14, 15, 19, 22), the K sweep (fig. 20) and its trend.
fn figures(p: &mut Paper, dir: &std::path::Path) -> anyhow::Result<()> {
    let (paper, rig) = (&p.table4[0], &p.table4[1]);
    fn trace<'a>(t: &'a Table4Runs, c: &str) -> Option<&'a RunTrace> {
        t.run(c).map(|(tr, _)| tr)
    }
    let Some(none) = trace(paper, "none") else {
        return Ok(());
    };
    let window = rig_run::export::PlotOptions::around_event(none, 1.0, 4.0);
    let mode = p.mode.name();
    let mut out = Vec::new();
    for (fig, c) in [
        ("fig14", "rule-based"),
        ("fig15", "pulse"),
        ("fig19", "linear"),
        ("fig22", "gain-scheduled"),
    ] {
        let (Some(a), Some(b)) = (trace(paper, c), trace(rig, c)) else {
            continue;
        };
        let file = format!("{fig}-{c}.png");
        let l_paper = format!("{c} (paper ECU)");
        let l_rig = format!("{c} (rig ECU)");
        rig_run::export::plot_run(
            &dir.join(&file),
            &format!(
                "{}: {c} vs none ({mode}; paper {})",
                p.scenario,
                fig.replace("fig", "fig. ")
            ),
            &[("none", none), (l_paper.as_str(), a), (l_rig.as_str(), b)],
            &window,
        )?;
        out.push((
            file,
            format!(
                "{c} against none, paper's layout ((a) acceleration, (b) clutch torque, (c) wear, (d) clamp force; paper {})",
                fig.replace("fig", "fig. ")
            ),
        ));
    }
    let labels: Vec<String> = p
        .k_sweep
        .iter()
        .map(|(k, _, _)| format!("K = {k:.0}"))
        .collect();
    let runs: Vec<(&str, &RunTrace)> = labels
        .iter()
        .map(String::as_str)
        .zip(p.k_sweep.iter().map(|(_, t, _)| t))
        .collect();
    rig_run::export::plot_run(
        &dir.join("fig20-k-sweep.png"),
        &format!(
            "{}: linear, K = 200…1200, paper ECU (in-process; paper fig. 20)",
            p.scenario
        ),
        &runs,
        &window,
    )?;
    out.push((
        "fig20-k-sweep.png".into(),
        "linear at K = 200…1200 on the paper's ECU (paper fig. 20: (a) acceleration, (b) abrasion; here the four panels)".into(),
    ));
    let pts: Vec<(f64, f64, f64)> = p
        .k_sweep
        .iter()
        .map(|(k, _, a)| {
            (
                *k,
                a.metrics.shunt_overshoot_pct.unwrap_or(f64::NAN),
                a.metrics.clutch_work_j,
            )
        })
        .collect();
    rig_run::export::plot_sweep(
        &dir.join("fig20-trend.png"),
        &format!("{}: the fig. 20 trend, paper ECU", p.scenario),
        "K",
        &pts,
        (
            "shunt overshoot, active phase [%]",
            "clutch friction work [J]",
        ),
    )?;
    out.push((
        "fig20-trend.png".into(),
        "shunt (`shunt_overshoot_pct`) and wear (`clutch_work_j`) against K (paper fig. 20's claim)".into(),
    ));
    p.figures = out;
    Ok(())
}

/// `rig paper`.
pub fn cmd(a: PaperRequest) -> anyhow::Result<ExitCode> {
    let base = Base {
        scenario: a.scenario.clone(),
        sets: a.sets.clone(),
    };
    // Bad input first, before anything runs.
    for ecu in EcuChoice::BOTH {
        base.spec("linear", ecu, &[])?;
    }
    let dir = rig_run::pipeline::out_dir(&a.out, &format!("paper-{}", a.scenario))?;
    let started = std::time::Instant::now();
    let mut p = measure(&base, a.mode, &dir)?;
    figures(&mut p, &dir)?;
    let md = markdown::render(&p);
    std::fs::write(dir.join("paper.md"), &md)?;
    std::fs::write(
        dir.join("paper.json"),
        serde_json::to_string_pretty(&markdown::json(&p))? + "\n",
    )?;
    let claims: Vec<&rig_run::claims::Claim> = p.table4.iter().flat_map(|t| &t.claims).collect();
    let held = claims.iter().filter(|c| c.holds == Some(true)).count();
    println!(
        "rig paper: {} claims checked on 2 ECUs ({held} hold), {} figures, {:.1} s",
        claims.len(),
        p.figures.len(),
        started.elapsed().as_secs_f64()
    );
    println!("written to {}", dir.join("paper.md").display());
    Ok(ExitCode::SUCCESS)
}
