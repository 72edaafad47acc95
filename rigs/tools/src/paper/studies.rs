//! The runs behind `rig paper`: Table 4 on each ECU, and the studies of the
//! parameters the paper leaves open. In-process unless said otherwise;
//! every number the report prints is measured here, nothing is pasted.

use rig_run::claims::{self, Claim, PAPER_CONTROLLERS};
use rig_run::metrics::{Analysis, Metrics};
use rig_run::spec::RunSpec;
use rig_run::trace::RunTrace;

/// Which ECU a run uses (`controller.ecu`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EcuChoice {
    /// §3.7 as written: active to the end, no hand-back, no floor.
    Paper,
    /// The rig's default, with its activation window, hand-back and floor.
    Rig,
}

impl EcuChoice {
    pub const BOTH: [EcuChoice; 2] = [EcuChoice::Paper, EcuChoice::Rig];
    pub fn name(self) -> &'static str {
        match self {
            EcuChoice::Paper => "paper ECU",
            EcuChoice::Rig => "rig ECU",
        }
    }
    pub fn set(self) -> &'static str {
        match self {
            EcuChoice::Paper => "controller.ecu=paper",
            EcuChoice::Rig => "controller.ecu=rig",
        }
    }
}

/// The scenario and `--set`s every run starts from.
#[derive(Debug, Clone)]
pub struct Base {
    pub scenario: String,
    pub sets: Vec<String>,
}

impl Base {
    /// The sets of a run on `ecu` with `extra` on top.
    pub fn sets(&self, ecu: EcuChoice, extra: &[String]) -> Vec<String> {
        let mut s = self.sets.clone();
        s.push(ecu.set().into());
        s.extend(extra.iter().cloned());
        s
    }
    pub fn spec(
        &self,
        controller: &str,
        ecu: EcuChoice,
        extra: &[String],
    ) -> anyhow::Result<RunSpec> {
        Ok(rig_run::expect::resolve(
            &self.scenario,
            Some(controller),
            &self.sets(ecu, extra),
        )?)
    }
}

pub use rig_run::inprocess::analyse_many;

/// The five controllers of Table 4's figures: `none` first.
pub fn table4_controllers() -> Vec<String> {
    std::iter::once("none")
        .chain(PAPER_CONTROLLERS)
        .map(str::to_string)
        .collect()
}

/// Table 4 on one ECU: the runs (with traces, for the figures) and the claims.
pub struct Table4Runs {
    pub ecu: EcuChoice,
    pub rows: Vec<(String, RunTrace, Analysis)>,
    pub claims: Vec<Claim>,
}

impl Table4Runs {
    pub fn analyses(&self) -> Vec<(String, &Analysis)> {
        self.rows.iter().map(|(n, _, a)| (n.clone(), a)).collect()
    }
    pub fn metrics(&self, controller: &str) -> Option<&Metrics> {
        self.run(controller).map(|(_, m)| m)
    }
    /// A controller's trace and metrics.
    pub fn run(&self, controller: &str) -> Option<(&RunTrace, &Metrics)> {
        self.rows
            .iter()
            .find(|(n, _, _)| n == controller)
            .map(|(_, t, a)| (t, &a.metrics))
    }
}

/// The study of the rig's additions: per paper controller, its wear with
/// the rig's ECU split by phase (the activation window, the hand-back),
/// without the floor, and with the paper's ECU — whole and after the time
/// the rig's window ends (what the window cuts off).
#[derive(Debug, Clone)]
pub struct AdditionsRow {
    pub controller: String,
    pub rig_j: f64,
    /// Rig ECU: work while the law acts (inside the activation window) [J].
    pub window_j: f64,
    /// Rig ECU: work in the hand-back [J].
    pub handback_j: f64,
    /// Rig ECU with `min_clamp_force_n = 0` [J].
    pub rig_no_floor_j: f64,
    pub paper_j: f64,
    /// Paper ECU: work after the rig's window ends (event + `window_s`) [J].
    pub paper_after_window_j: Option<f64>,
    /// Rig ECU: how long the law acted before the hand-back [s].
    pub window_s: Option<f64>,
    pub paper_final_slip_rad_s: Option<f64>,
    pub rig_lockup_s: Option<f64>,
}

/// The first ECU step in one of `modes`: its plant tick.
fn first_tick_in(trace: &RunTrace, modes: &[u32]) -> Option<u64> {
    trace
        .controller
        .iter()
        .find(|c| modes.contains(&c.mode))
        .map(|c| c.header.tick)
}

/// The plant's cumulative clutch work at `tick` [J].
fn work_at(trace: &RunTrace, tick: u64) -> Option<f64> {
    trace
        .plant
        .iter()
        .take_while(|p| p.header.tick <= tick)
        .last()
        .map(|p| p.clutch_work_j)
}

pub fn additions(
    base: &Base,
    paper: &Table4Runs,
    rig: &Table4Runs,
) -> anyhow::Result<Vec<AdditionsRow>> {
    let specs: Vec<RunSpec> = PAPER_CONTROLLERS
        .iter()
        .map(|c| {
            base.spec(
                c,
                EcuChoice::Rig,
                &["controller.min_clamp_force_n=0".into()],
            )
        })
        .collect::<Result<_, _>>()?;
    let tick_s = specs.first().map_or(1e-3, |s| s.params.sim.tick_s);
    let no_floor = analyse_many(&specs)?;
    Ok(PAPER_CONTROLLERS
        .iter()
        .zip(no_floor)
        .filter_map(|(c, nf)| {
            let (rt, r) = rig.run(c)?;
            let (pt, p) = paper.run(c)?;
            let active = first_tick_in(rt, &[1]);
            let handback = first_tick_in(rt, &[2, 3]);
            let paper_after_window_j = handback
                .and_then(|hb| work_at(pt, hb))
                .map(|w| p.clutch_work_j - w);
            Some(AdditionsRow {
                controller: c.to_string(),
                rig_j: r.clutch_work_j,
                window_j: r.clutch_work_active_j.unwrap_or(0.0),
                handback_j: r.clutch_work_handback_j.unwrap_or(0.0),
                rig_no_floor_j: nf.metrics.clutch_work_j,
                paper_j: p.clutch_work_j,
                paper_after_window_j,
                window_s: active
                    .zip(handback)
                    .map(|(a, hb)| hb.saturating_sub(a) as f64 * tick_s),
                paper_final_slip_rad_s: p.final_slip_rad_s,
                rig_lockup_s: r.lockup_time_s,
            })
        })
        .collect())
}

/// Gains of the eq. 36 μ × K study (linear's K).
pub const MU_K_GAINS: [f64; 4] = [200.0, 400.0, 600.0, 800.0];

/// One cell of the μ × K study: Table 4's controllers with linear at K.
#[derive(Debug, Clone)]
pub struct MuKRow {
    pub ecu: EcuChoice,
    pub mu: &'static str,
    pub gain: f64,
    /// none, rule-based, pulse, linear (at `gain`), gain-scheduled (eq. 51 as written).
    pub metrics: Vec<(String, Metrics)>,
    /// Table 4's columns and the damping claim on these runs.
    pub performance_holds: bool,
    pub wear_holds: bool,
    pub damps_all: bool,
}

impl MuKRow {
    pub fn get(&self, c: &str) -> Option<&Metrics> {
        self.metrics.iter().find(|(n, _)| n == c).map(|(_, m)| m)
    }
}

/// Table 4's verdicts on one set of runs: (performance, wear, damps all).
pub fn table4_verdicts(rows: &[(String, Metrics)]) -> (bool, bool, bool) {
    let get = |c: &str| rows.iter().find(|(n, _)| n == c).map(|(_, m)| m);
    let column = |col: usize, value: fn(&Metrics) -> Option<f64>| {
        let rated: Option<Vec<(&str, &str, f64)>> = claims::TABLE4
            .iter()
            .map(|(n, perf, wear)| {
                get(n)
                    .and_then(value)
                    .map(|v| (*n, if col == 1 { *perf } else { *wear }, v))
            })
            .collect();
        rated.is_some_and(|r| claims::follows_ratings(&r))
    };
    let perf = column(1, |m| m.residual_rms_mps2);
    let wear = column(2, |m| Some(m.clutch_work_j));
    let damps = match get("none").and_then(|m| m.accel_p2p_first_mps2) {
        Some(b) => PAPER_CONTROLLERS.iter().all(|c| {
            get(c)
                .and_then(|m| m.accel_p2p_first_mps2)
                .is_some_and(|p| p < b)
        }),
        None => false,
    };
    (perf, wear, damps)
}

/// Eq. 36's μ (stick / slip) × linear's K, on both ECUs.
pub fn mu_k(base: &Base) -> anyhow::Result<Vec<MuKRow>> {
    let mut specs = Vec::new();
    let mut cells = Vec::new();
    for ecu in EcuChoice::BOTH {
        for mu in ["stick", "slip"] {
            let m = format!("controller.eq36_mu={mu}");
            let at = specs.len();
            for c in ["none", "rule-based", "pulse", "gain-scheduled"] {
                specs.push(base.spec(c, ecu, std::slice::from_ref(&m))?);
            }
            for k in MU_K_GAINS {
                specs.push(base.spec(
                    "linear",
                    ecu,
                    &[m.clone(), format!("controller.gain={k}")],
                )?);
            }
            cells.push((ecu, mu, at));
        }
    }
    let a = analyse_many(&specs)?;
    let mut out = Vec::new();
    for (ecu, mu, at) in cells {
        let fixed = ["none", "rule-based", "pulse", "gain-scheduled"];
        for (j, k) in MU_K_GAINS.iter().enumerate() {
            let mut metrics: Vec<(String, Metrics)> = fixed
                .iter()
                .enumerate()
                .map(|(i, c)| (c.to_string(), a[at + i].metrics.clone()))
                .collect();
            metrics.push(("linear".into(), a[at + fixed.len() + j].metrics.clone()));
            let (performance_holds, wear_holds, damps_all) = table4_verdicts(&metrics);
            out.push(MuKRow {
                ecu,
                mu,
                gain: *k,
                metrics,
                performance_holds,
                wear_holds,
                damps_all,
            });
        }
    }
    Ok(out)
}

/// Initial speeds of the speed study [m/s]; `None` = the scenario's own
/// (steady cruise at the initial torque).
pub const SPEEDS_MPS: [Option<f64>; 4] = [Some(5.0), Some(8.0), None, Some(15.0)];

/// One initial speed: the K trend and Table 4's verdicts there.
#[derive(Debug, Clone)]
pub struct SpeedRow {
    pub ecu: EcuChoice,
    pub speed_mps: Option<f64>,
    /// The speed the run started at (the scenario's own when `speed_mps` is None).
    pub started_mps: f64,
    pub k_trend: Claim,
    pub rho: claims::KTrend,
    pub performance_holds: bool,
    pub wear_holds: bool,
    pub damps_all: bool,
}

/// The vehicle speed a run starts at [m/s] (the scenario's cruise
/// equilibrium when it gives none).
pub fn start_speed_mps(spec: &RunSpec) -> anyhow::Result<f64> {
    let d = &spec.drive;
    let op = plant_rt::OperatingPoint {
        gear: d.gear,
        engine_torque_nm: d.engine_torque.initial(),
        vehicle_speed_mps: d.initial_speed_mps,
        road_gradient_rad: d.road_gradient_rad,
        clamp_force_n: spec.params.clutch.nominal_clamp_force_n,
    };
    let (_, eq) =
        plant_rt::driveline_at(&spec.params, &op).map_err(|e| anyhow::anyhow!("{}", e.reason))?;
    Ok(eq.state.vehicle_speed_mps())
}

pub fn speeds(base: &Base) -> anyhow::Result<Vec<SpeedRow>> {
    let mut specs = Vec::new();
    let mut cells = Vec::new();
    for ecu in EcuChoice::BOTH {
        for v in SPEEDS_MPS {
            let extra: Vec<String> = v
                .map(|v| format!("drive.initial_speed_mps={v}"))
                .into_iter()
                .collect();
            let at = specs.len();
            for c in table4_controllers() {
                specs.push(base.spec(&c, ecu, &extra)?);
            }
            for k in claims::K_SWEEP {
                let mut e = extra.clone();
                e.push(format!("controller.gain={k}"));
                specs.push(base.spec("linear", ecu, &e)?);
            }
            cells.push((ecu, v, at));
        }
    }
    let a = analyse_many(&specs)?;
    let n4 = table4_controllers().len();
    let mut out = Vec::new();
    for (ecu, v, at) in cells {
        let rows: Vec<(String, Metrics)> = table4_controllers()
            .into_iter()
            .enumerate()
            .map(|(i, c)| (c, a[at + i].metrics.clone()))
            .collect();
        let (performance_holds, wear_holds, damps_all) = table4_verdicts(&rows);
        let pts: Vec<(f64, Metrics)> = claims::K_SWEEP
            .iter()
            .enumerate()
            .map(|(j, &k)| (k, a[at + n4 + j].metrics.clone()))
            .collect();
        let started_mps = start_speed_mps(&specs[at])?;
        out.push(SpeedRow {
            ecu,
            speed_mps: v,
            started_mps,
            k_trend: claims::k_trend_claim("K trend", &pts),
            rho: claims::KTrend::of(&pts),
            performance_holds,
            wear_holds,
            damps_all,
        });
    }
    Ok(out)
}

/// Gains of the chatter search (linear, the paper's ECU).
pub const CHATTER_GAINS: [f64; 12] = [
    400.0, 500.0, 600.0, 700.0, 800.0, 1000.0, 1500.0, 2000.0, 3000.0, 4000.0, 5000.0, 6000.0,
];
/// Chatter: the clutch sticks and slips more often than this while active [1/s]
/// (the rig's limit-cycle warning level).
pub const CHATTER_STICK_SLIP_PER_S: f64 = rig_run::metrics::LIMIT_CYCLE_STICK_SLIP_PER_S;

/// The sampled loop of the I-type law and where it chatters.
#[derive(Debug, Clone)]
pub struct Stability {
    /// Eq. 36's μ of the sweep ("stick" or "slip").
    pub mu: &'static str,
    /// Sampled loop gain K·n·T/I_c per unit K [1/K].
    pub loop_gain_per_k: f64,
    /// n, I_c [kg·m²], T [s].
    pub ratio: f64,
    pub lumped_inertia: f64,
    pub period_s: f64,
    /// (K, stick-slip /s, command reversals /s, first p2p, clutch work J), paper's ECU.
    pub sweep: Vec<(f64, f64, f64, f64, f64)>,
}

impl Stability {
    /// The K at which the sampled loop gain reaches 2 (e[k+1] = (1 − g)·e[k]).
    pub fn bound_k(&self) -> f64 {
        2.0 / self.loop_gain_per_k
    }
    /// The first swept K that chatters.
    pub fn chatter_onset(&self) -> Option<f64> {
        self.sweep
            .iter()
            .find(|p| p.1 > CHATTER_STICK_SLIP_PER_S)
            .map(|p| p.0)
    }
}

pub fn stability(base: &Base, ecu: EcuChoice, mu: &'static str) -> anyhow::Result<Stability> {
    let m = format!("controller.eq36_mu={mu}");
    let spec = base.spec("linear", ecu, std::slice::from_ref(&m))?;
    let model = plant_rt::SimplifiedModel::new(&spec.params, spec.drive.gear)
        .map_err(|e| anyhow::anyhow!("{}", e.reason))?;
    let period_s = spec.controller_params.period_s();
    let specs: Vec<RunSpec> = CHATTER_GAINS
        .iter()
        .map(|k| base.spec("linear", ecu, &[m.clone(), format!("controller.gain={k}")]))
        .collect::<Result<_, _>>()?;
    let a = analyse_many(&specs)?;
    Ok(Stability {
        mu,
        loop_gain_per_k: model.ratio * period_s / model.lumped_inertia_kg_m2,
        ratio: model.ratio,
        lumped_inertia: model.lumped_inertia_kg_m2,
        period_s,
        sweep: CHATTER_GAINS
            .iter()
            .zip(&a)
            .map(|(&k, a)| {
                let m = &a.metrics;
                (
                    k,
                    m.stick_slip_per_s.unwrap_or(0.0),
                    m.command_reversals_per_s.unwrap_or(0.0),
                    m.accel_p2p_first_mps2.unwrap_or(f64::NAN),
                    m.clutch_work_j,
                )
            })
            .collect(),
    })
}

/// Readings of eq. 51 that raise K sooner, against the schedule as the rig
/// reads it (t from the activation) and constant K = 600.
#[derive(Debug, Clone)]
pub struct ScheduleRow {
    pub reading: String,
    pub sets: Vec<String>,
    pub metrics: Metrics,
}

pub fn schedule_readings(
    base: &Base,
    ecu: EcuChoice,
    event_s: f64,
) -> anyhow::Result<Vec<ScheduleRow>> {
    // t as absolute time: K = 600 + 600 (t − 0.3) from the activation on,
    // i.e. K(0) = 600 + 600 (t_event − 0.3) and no hold.
    let k_abs = 600.0 + 600.0 * (event_s - 0.3);
    let readings: Vec<(String, Vec<String>, &str)> = vec![
        ("constant K = 600 (linear)".into(), vec![], "linear"),
        (
            "eq. 51, t from the activation (the rig's reading)".into(),
            vec![],
            "gain-scheduled",
        ),
        (
            format!("eq. 51, t as absolute time (K from {k_abs:.0})"),
            vec![
                format!("controller.gain={k_abs}"),
                "controller.schedule_hold_s=0".into(),
            ],
            "gain-scheduled",
        ),
        (
            "eq. 51, slope × 10".into(),
            vec!["controller.schedule_slope_per_s=6000".into()],
            "gain-scheduled",
        ),
        (
            "eq. 51, slope × 100".into(),
            vec!["controller.schedule_slope_per_s=60000".into()],
            "gain-scheduled",
        ),
    ];
    let specs: Vec<RunSpec> = readings
        .iter()
        .map(|(_, s, c)| base.spec(c, ecu, s))
        .collect::<Result<_, _>>()?;
    let a = analyse_many(&specs)?;
    Ok(readings
        .into_iter()
        .zip(a)
        .map(|((reading, sets, _), a)| ScheduleRow {
            reading,
            sets,
            metrics: a.metrics,
        })
        .collect())
}

/// Why pulse wears, on one ECU: N′ = 0 (pulse off) and the slip speed over
/// the active phase, against the friction eq. 36 assumes.
#[derive(Debug, Clone)]
pub struct PulseWhy {
    pub ecu: EcuChoice,
    /// Pulse as written [J].
    pub pulse_j: f64,
    /// Pulse with N′ = 0 (N = N_ave only) [J].
    pub no_pulse_j: f64,
    /// Slip speed 0.5 s after the activation and at the end of the active
    /// phase (the end of the run on the paper's ECU) [rad/s].
    pub slip_early_rad_s: f64,
    pub slip_end_rad_s: f64,
    /// μ(ω) the plant's clutch slides at, at the end of the active phase,
    /// over eq. 36's μ_stick.
    pub mu_ratio_end: f64,
    pub mu_stick: f64,
    /// Lock-up after the event (None: slipping at the end) [s].
    pub lockup_s: Option<f64>,
}

/// After the activation, the slip is read this late as "early" [s].
pub const PULSE_EARLY_S: f64 = 0.5;

pub fn pulse_why(base: &Base, t: &Table4Runs) -> anyhow::Result<Option<PulseWhy>> {
    let Some((trace, m)) = t.run("pulse") else {
        return Ok(None);
    };
    let spec = base.spec("pulse", t.ecu, &["controller.pulse_amplitude_n=0".into()])?;
    let off = analyse_many(std::slice::from_ref(&spec))?;
    // The active phase from the ECU's recorded modes.
    let active: Vec<u64> = trace
        .controller
        .iter()
        .filter(|c| c.mode == 1)
        .map(|c| c.header.tick)
        .collect();
    let (Some(&first), Some(&last)) = (active.first(), active.last()) else {
        return Ok(None);
    };
    let tick_s = spec.params.sim.tick_s;
    let slip_at = |tick: u64| {
        trace
            .plant
            .iter()
            .find(|p| p.header.tick >= tick)
            .map_or(f64::NAN, |p| p.clutch_slip_speed_rad_s)
    };
    let slip_end = slip_at(last);
    let c = &spec.params.clutch;
    let mu_end = plant_rt::sliding_mu(
        c.mu_slip,
        c.mu_stick,
        c.stribeck_speed_rad_s,
        c.mu_viscous_s_per_rad,
        slip_end,
    );
    Ok(Some(PulseWhy {
        ecu: t.ecu,
        pulse_j: m.clutch_work_j,
        no_pulse_j: off[0].metrics.clutch_work_j,
        slip_early_rad_s: slip_at(first + (PULSE_EARLY_S / tick_s) as u64),
        slip_end_rad_s: slip_end,
        mu_ratio_end: mu_end / c.mu_stick,
        mu_stick: c.mu_stick,
        lockup_s: m.lockup_time_s,
    }))
}

/// §3.6's "stable for any K > 0" (eq. 50), judged on the chatter sweeps:
/// holds when no swept K chatters.
pub fn stability_claim(sweeps: &[Stability]) -> Claim {
    let each: Vec<String> = sweeps
        .iter()
        .map(|st| {
            format!(
                "eq. 36 on μ_{}: {}",
                st.mu,
                st.chatter_onset().map_or(
                    format!(
                        "no chatter up to K = {:.0}",
                        st.sweep.last().map_or(f64::NAN, |p| p.0)
                    ),
                    |k| format!("chatters from K = {k:.0}")
                )
            )
        })
        .collect();
    let st = sweeps.first();
    Claim {
        claim: "the I-type loop is stable for any K > 0".into(),
        source: "§3.6, eq. 50".into(),
        metric: "stick_slip_per_s (chatter above the limit-cycle level), against the sampled loop gain K·n·T/I_c".into(),
        holds: Some(sweeps.iter().all(|s| s.chatter_onset().is_none())),
        evidence: format!(
            "linear on the paper's ECU, K = {}; {}. Eq. 50 holds in continuous time; sampled every T = {} s the loop e[k+1] = (1 − K·n·T/I_c)·e[k] (n = {}, I_c = {} kg·m²) has the gain {} at K = 600 and is unstable beyond 2, at K = {}",
            CHATTER_GAINS.map(|k| format!("{k:.0}")).join(", "),
            each.join("; "),
            st.map_or("–".into(), |s| format!("{:.3}", s.period_s)),
            st.map_or("–".into(), |s| format!("{:.2}", s.ratio)),
            st.map_or("–".into(), |s| format!("{:.1}", s.lumped_inertia)),
            st.map_or("–".into(), |s| format!("{:.2}", 600.0 * s.loop_gain_per_k)),
            st.map_or("–".into(), |s| format!("{:.0}", s.bound_k())),
        ),
    }
}
