//! `paper.md` and `paper.json`: formatting only, every number from the runs.

use serde_json::json;

use controller_rt::ControllerKind;

use super::studies::{EcuChoice, MuKRow, Table4Runs};
use super::Paper;
use rig_run::claims::{Claim, TABLE4};
use rig_run::metrics::Metrics;

fn f(v: Option<f64>, prec: usize) -> String {
    v.map_or("–".into(), |x| format!("{x:.prec$}"))
}

fn mark(h: Option<bool>) -> &'static str {
    match h {
        Some(true) => "✓",
        Some(false) => "✗",
        None => "–",
    }
}

fn yes(b: bool) -> &'static str {
    if b {
        "✓"
    } else {
        "✗"
    }
}

fn speed(v: Option<f64>, started: f64) -> String {
    match v {
        Some(v) => format!("{v:.1}"),
        None => format!("{started:.1} (the scenario's)"),
    }
}

/// Table 4 on one ECU, the paper's ratings beside the measured figures.
fn table4(t: &Table4Runs) -> String {
    let none = t.metrics("none");
    let mut s = format!("### {} (`{}`)\n\n", t.ecu.name(), t.ecu.set());
    s += "| controller | paper: performance | residual RMS [m/s²] | first p2p [m/s²] (vs none) | shunt [%] | hand-back bump [%] | settling [s] (/ none) | shuffle [Hz] | paper: clutch wear | clutch work [J] | of it in the hand-back [J] | lock-up [s] | warnings |\n";
    s += "|---|---|---:|---:|---:|---:|---:|---:|---|---:|---:|---:|---|\n";
    for (name, _, a) in &t.rows {
        let m = &a.metrics;
        let (perf, wear) = TABLE4
            .iter()
            .find(|r| r.0 == name)
            .map_or(("(baseline)", "(baseline)"), |r| (r.1, r.2));
        let red = none.and_then(|b| rig_run::claims::p2p_reduction_pct(m, b));
        let rel = none.and_then(|b| rig_run::claims::settling_vs_none(m, b));
        let warnings: Vec<&str> = a.warnings.iter().map(|w| w.kind.as_str()).collect();
        s += &format!(
            "| {name} | {perf} | {} | {} ({}) | {} | {} | {} ({}) | {} | {wear} | {:.0} | {} | {} | {} |\n",
            f(m.residual_rms_mps2, 3),
            f(m.accel_p2p_first_mps2, 3),
            red.map_or("–".into(), |r| format!("{r:+.0} %")),
            f(m.shunt_overshoot_pct, 1),
            f(m.handback_bump_pct, 1),
            f(m.settling_time_s, 2),
            f(rel, 2),
            f(m.shuffle_freq_hz, 2),
            m.clutch_work_j,
            f(m.clutch_work_handback_j, 0),
            f(m.lockup_time_s, 2),
            if warnings.is_empty() {
                "–".into()
            } else {
                warnings.join(", ")
            },
        );
    }
    s += "\nTable 4's columns, judged on these runs:\n\n";
    for c in t.claims.iter().filter(|c| c.claim.starts_with("Table 4")) {
        s += &format!(
            "- {} {} — metric `{}`: {}\n",
            mark(c.holds),
            c.claim,
            c.metric,
            c.evidence
        );
    }
    s + "\n"
}

/// μ × K cells of one ECU where `pred` holds, or "no cell …".
fn cells(p: &Paper, ecu: EcuChoice, pred: &dyn Fn(&MuKRow) -> bool) -> String {
    let v: Vec<String> = p
        .mu_k
        .iter()
        .filter(|r| r.ecu == ecu && pred(r))
        .map(|r| format!("μ_{} K = {:.0}", r.mu, r.gain))
        .collect();
    if v.is_empty() {
        "no cell of the μ × K study".into()
    } else {
        v.join(", ")
    }
}

/// What the studies measured about a claim: the reason where it fails
/// ("why"), or what qualifies a verdict ("but"); each from this run's numbers.
fn note(p: &Paper, t: &Table4Runs, c: &Claim) -> Option<(&'static str, String)> {
    let failed = c.holds == Some(false);
    let why = |text: String| Some(("why (measured)", text));
    let m = |n: &str| t.metrics(n);
    let cl = c.claim.as_str();
    if cl.contains("damps the shuffle") {
        return failed.then(|| {
            (
                "why (measured)",
                format!(
                    "a controller's first p2p is not below none's (above); on this ECU every controller damps in: {}",
                    cells(p, t.ecu, &|r| r.damps_all)
                ),
            )
        });
    }
    if cl.contains("(by settling)") {
        return settling_note(t, failed);
    }
    if cl.contains("(by first peak-to-peak)") && failed {
        return why(format!(
            "at K = 600 the I-type lets the first shunt through before its integrator has pulled the torque down (shunt over the active phase: linear {} %, rule-based {} %, pulse {} %); it damps what follows (residual RMS: linear {}, rule-based {}, pulse {} m/s²)",
            f(m("linear").and_then(|x| x.shunt_overshoot_pct), 1),
            f(m("rule-based").and_then(|x| x.shunt_overshoot_pct), 1),
            f(m("pulse").and_then(|x| x.shunt_overshoot_pct), 1),
            f(m("linear").and_then(|x| x.residual_rms_mps2), 3),
            f(m("rule-based").and_then(|x| x.residual_rms_mps2), 3),
            f(m("pulse").and_then(|x| x.residual_rms_mps2), 3),
        ));
    }
    if cl.starts_with("Table 4 'Performance'") && failed {
        return why(format!(
            "the measured order differs (above); on this ECU the column reproduces in: {}",
            cells(p, t.ecu, &|r| r.performance_holds)
        ));
    }
    if cl.starts_with("Table 4 'Clutch wear'") && failed {
        return wear_note(p, t);
    }
    if cl.contains("pulse has the least") && failed {
        return pulse_note(p, t);
    }
    if cl.contains("larger K") {
        return speed_note(p, t, failed);
    }
    if cl.contains("about halves") && failed {
        return halves_note(p, t);
    }
    if cl.contains("stable for any K") && failed {
        return why("the ECU is sampled and the clutch switches between stick and slip: the chatter table below".into());
    }
    None
}

/// The `(by settling)` claim: why `none` settles sooner.
fn settling_note(t: &Table4Runs, failed: bool) -> Option<(&'static str, String)> {
    let m = |n: &str| t.metrics(n);
    let none = m("none").and_then(|x| x.settling_time_s)?;
    let controllers = ["rule-based", "pulse", "linear"];
    let beats_all = controllers.iter().all(|n| {
        m(n).and_then(|x| x.settling_time_s)
            .is_none_or(|s| s > none)
    });
    if !failed && !beats_all {
        return None;
    }
    let rows: Vec<String> = controllers
        .iter()
        .filter_map(|n| {
            m(n).map(|x| {
                format!(
                    "{n} settles {} s, locks up {} s",
                    f(x.settling_time_s, 2),
                    f(x.lockup_time_s, 2)
                )
            })
        })
        .collect();
    Some((
        if failed { "why (measured)" } else { "but (measured)" },
        format!(
            "`none` settles sooner ({none:.2} s) than every controller{}; settling (the last exit from ±5 % of the step) mostly times the clutch's lock-up, which the ECU's ending sets, not the damping: {}. The residual RMS above is the metric that says how much oscillation is left",
            if beats_all { "" } else { " but one" },
            rows.join("; ")
        ),
    ))
}

/// Table 4's wear column: where the work goes.
fn wear_note(p: &Paper, t: &Table4Runs) -> Option<(&'static str, String)> {
    let why = |text: String| Some(("why (measured)", text));
    let pulse = p.pulse.iter().find(|w| w.ecu == t.ecu);
    let share: Vec<String> = p
        .additions
        .iter()
        .map(|a| match t.ecu {
            EcuChoice::Rig => format!(
                "{} {:.0} J, {:.0} % of it in the hand-back",
                a.controller,
                a.rig_j,
                100.0 * a.handback_j / a.rig_j.max(1e-9),
            ),
            EcuChoice::Paper => format!(
                "{} {:.0} J, slipping {} rad/s at the end",
                a.controller,
                a.paper_j,
                f(a.paper_final_slip_rad_s, 1)
            ),
        })
        .collect();
    let sliding = pulse.map_or(String::new(), |w| {
        format!(
            "; eq. 36 on μ_stick = {:.2} asks for the force at which the clutch *breaks away*, but a sliding clutch passes μ(ω)/μ_stick = {:.3} of it (pulse, end of the active phase), so rule-based and pulse, which sit at or below that force, keep slipping",
            w.mu_stick, w.mu_ratio_end
        )
    });
    why(format!(
        "{}{sliding}. On this ECU the wear column reproduces in: {}; both columns at once in: {}",
        share.join(", "),
        cells(p, t.ecu, &|r| r.wear_holds),
        cells(p, t.ecu, &|r| r.wear_holds && r.performance_holds)
    ))
}

/// "pulse has the least": what the pulsing does not change.
fn pulse_note(p: &Paper, t: &Table4Runs) -> Option<(&'static str, String)> {
    let why = |text: String| Some(("why (measured)", text));
    let pulse = p.pulse.iter().find(|w| w.ecu == t.ecu);
    let w = pulse?;
    let slip_mu = p
        .mu_k
        .iter()
        .find(|r| r.ecu == t.ecu && r.mu == "slip")
        .and_then(|r| r.get("pulse"))
        .map_or("–".into(), |m| format!("{:.0}", m.clutch_work_j));
    why(format!(
        "not the pulsing: with N′ = 0 pulse still does {:.0} J (as written {:.0} J). N_ave comes from eq. 36 with μ_stick = {:.2}, but the sliding clutch passes μ(ω)/μ_stick = {:.3} of the torque it must carry (at the end of the active phase), so the slip grows from {:.1} rad/s {} s after the activation to {:.1} rad/s at its end and {}; with eq. 36 on μ_slip (Table 2) pulse does {slip_mu} J on this ECU (μ × K study)",
        w.no_pulse_j,
        w.pulse_j,
        w.mu_stick,
        w.mu_ratio_end,
        w.slip_early_rad_s,
        super::studies::PULSE_EARLY_S,
        w.slip_end_rad_s,
        match (t.ecu, w.lockup_s) {
            (_, None) => "never closes: the clutch slips to the end of the run".to_string(),
            (EcuChoice::Rig, Some(l)) => format!("closes only in the hand-back (lock-up {l:.2} s after the event)"),
            (EcuChoice::Paper, Some(l)) => format!("closes {l:.2} s after the event"),
        }
    ))
}

/// "larger K": the trend against the initial speed.
fn speed_note(p: &Paper, t: &Table4Runs, failed: bool) -> Option<(&'static str, String)> {
    let rhos: Vec<String> = p
        .speeds
        .iter()
        .filter(|r| r.ecu == t.ecu)
        .map(|r| {
            format!(
                "{} m/s: ρ(K, shunt) {:.2}, ρ(K, slip) {:.2}, ρ(K, first peak) {:.2}",
                speed(r.speed_mps, r.started_mps),
                r.rho.shunt,
                r.rho.slip,
                r.rho.first_peak
            )
        })
        .collect();
    Some((
        if failed {
            "why (measured)"
        } else {
            "but (measured)"
        },
        format!(
            "the trend depends on the initial speed, which the paper does not give: {}",
            rhos.join("; ")
        ),
    ))
}

/// "about halves": why eq. 51 changes little.
fn halves_note(p: &Paper, t: &Table4Runs) -> Option<(&'static str, String)> {
    let why = |text: String| Some(("why (measured)", text));
    let m = |n: &str| t.metrics(n);
    let sim = &p.simplified;
    let rates = sim
        .iter()
        .map(|r| {
            format!(
                "{} K = {:.0}: {:.1e}",
                r.kind.name(),
                r.gain,
                r.slip_rate_rad_s2
            )
        })
        .collect::<Vec<_>>()
        .join(", ");
    let pair = sim
        .iter()
        .find(|r| r.kind == ControllerKind::Linear && r.gain == 600.0)
        .zip(sim.iter().find(|r| r.kind == ControllerKind::GainScheduled));
    let same = pair.map_or(String::new(), |(l, g)| {
        format!(
            "; K = 600 and eq. 51 leave the same slip ({:.2} / {:.2} rad/s) and do the same work ({:.0} / {:.0} J)",
            l.final_slip_rad_s, g.final_slip_rad_s, l.clutch_work_j, g.clutch_work_j
        )
    });
    let lockup = m("gain-scheduled").and_then(|x| x.lockup_time_s);
    let k_at = lockup.map(|l| 600.0 + 600.0 * (l - 0.3).max(0.0));
    let readings: Vec<String> = p
        .schedule
        .iter()
        .map(|r| {
            format!(
                "{} {:.0} J ({} stick↔slip/s)",
                r.reading,
                r.metrics.clutch_work_j,
                f(r.metrics.stick_slip_per_s, 1)
            )
        })
        .collect();
    let onsets = chatter_onsets(p);
    why(format!(
        "once a = a_d the slip rate is ṡ = (T_f − T_c*)/I_f − n·a_d (eqs. 6, 41, 44): no K in it. On the simplified model under the I-type law (unit-tested) it is {rates} rad/s² (closed form {:.1e}){same}: eq. 51 raises K after the transient, when there is nothing left for it to act on. {}Readings of eq. 51 that raise K sooner (paper's ECU): {}; the sampled loop gain K·n·T/I_c passes 2 at K = {} (eq. 50's \"stable for any K\" holds in continuous time only) and the measured chatter starts at {}. The paper's \"halves\" compares fig. 19c with fig. 22d, which its own caption calls the clamp-force panel (22c is the wear)",
        sim.first().map_or(f64::NAN, |r| r.closed_form_rad_s2),
        lockup.map_or(String::new(), |l| format!(
            "Here the clutch locks up {l:.2} s after the event, where eq. 51 (t from the activation) has only reached K = {}. ",
            f(k_at, 0)
        )),
        readings.join("; "),
        p.stability.first().map_or("–".into(), |s| format!("{:.0}", s.bound_k())),
        onsets.join(", ")
    ))
}

/// Every claim, both ECUs, with the measured reason where it fails.
fn claims(p: &Paper) -> String {
    let mut s = String::from("## The claims of §4–§5\n\n");
    s += "Each verdict names the `summary.json` metric it stands on; every ✗ comes with the measured reason, and a ✓ that a study qualifies with a \"but\" (both from the studies below, re-measured by this command).\n\n";
    let (paper, rig) = (&p.table4[0], &p.table4[1]);
    for (i, c) in paper.claims.iter().enumerate() {
        s += &format!("### {} ({}; metric `{}`)\n\n", c.claim, c.source, c.metric);
        for t in [paper, rig] {
            if let Some(c) = t.claims.get(i) {
                s += &format!("- {} **{}**: {}\n", mark(c.holds), t.ecu.name(), c.evidence);
                if let Some((label, text)) = note(p, t, c) {
                    s += &format!("  - {label}: {text}\n");
                }
            }
        }
        s += "\n";
    }
    let c = &p.stability_claim;
    s += &format!("### {} ({}; metric `{}`)\n\n", c.claim, c.source, c.metric);
    s += &format!(
        "- {} **{}**: {}\n",
        mark(c.holds),
        EcuChoice::Paper.name(),
        c.evidence
    );
    if let Some((label, text)) = note(p, paper, c) {
        s += &format!("  - {label}: {text}\n");
    }
    s + "\n"
}

fn additions(p: &Paper) -> String {
    let mut s =
        String::from("### The rig's additions and their share of each controller's wear\n\n");
    s += "The rig's ECU adds (`rig list`, \"rig additions\"); `controller.ecu = \"paper\"` removes all three:\n\n";
    for (name, keys, what) in controller_rt::RIG_ADDITIONS {
        s += &format!("- **{name}** (`{keys}`): {what}\n");
    }
    s += "\nEach addition's share of each controller's wear (`clutch_work_j`, split by the ECU's recorded mode into `clutch_work_active_j` and `clutch_work_handback_j`): the **hand-back**'s is the work done while it closes the slip; the **floor**'s is the rig's wear less the rig's wear with `min_clamp_force_n = 0`; the **activation window**'s is what the paper's ECU, active to the end, does after the time the rig's window ends (the wear the window replaces by the hand-back).\n\n";
    s += "| controller | rig ECU [J] | window: law acts [s] | in the window [J] | hand-back [J] (share) | floor: rig − rig without it [J] (share) | paper ECU [J] | paper ECU after the window [J] (share) | paper ECU: slip at the end [rad/s] | rig ECU: lock-up [s] |\n|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n";
    let pct = |part: f64, whole: f64| {
        if whole.abs() > 1e-9 {
            format!("{:.0} %", 100.0 * part / whole)
        } else {
            "–".into()
        }
    };
    for a in &p.additions {
        let floor = a.rig_j - a.rig_no_floor_j;
        s += &format!(
            "| {} | {:.0} | {} | {:.0} | {:.0} ({}) | {:+.0} ({}) | {:.0} | {} | {} | {} |\n",
            a.controller,
            a.rig_j,
            f(a.window_s, 2),
            a.window_j,
            a.handback_j,
            pct(a.handback_j, a.rig_j),
            floor,
            pct(floor, a.rig_j),
            a.paper_j,
            a.paper_after_window_j
                .map_or("–".into(), |w| format!("{w:.0} ({})", pct(w, a.paper_j))),
            f(a.paper_final_slip_rad_s, 1),
            f(a.rig_lockup_s, 2)
        );
    }
    s + "\n"
}

fn mu_k(p: &Paper) -> String {
    let mut s = String::from("### Eq. 36's friction coefficient × K\n\n");
    s += "Eq. 36 divides by a μ the paper does not pin down (Table 2 gives μ_stick and μ_slip); K is linear's gain (gain-scheduled keeps eq. 51 as written). Wear = `clutch_work_j`, performance = `residual_rms_mps2`, damping = `accel_p2p_first_mps2` below none's.\n\n";
    s += "| ECU | eq. 36 μ | K | wear: pulse / rule-based / gain-scheduled / linear [J] | wear column | residual RMS: linear / gain-sch. / rule-based / pulse [m/s²] | performance column | first p2p: none / rule / pulse / linear / g-s [m/s²] | all damp |\n|---|---|---:|---|:-:|---|:-:|---|:-:|\n";
    for r in &p.mu_k {
        let w = |c: &str| r.get(c).map_or(f64::NAN, |m| m.clutch_work_j);
        let q = |c: &str| {
            r.get(c)
                .and_then(|m| m.residual_rms_mps2)
                .unwrap_or(f64::NAN)
        };
        let pp = |c: &str| {
            r.get(c)
                .and_then(|m| m.accel_p2p_first_mps2)
                .unwrap_or(f64::NAN)
        };
        s += &format!(
            "| {} | {} | {:.0} | {:.0} / {:.0} / {:.0} / {:.0} | {} | {:.3} / {:.3} / {:.3} / {:.3} | {} | {:.3} / {:.3} / {:.3} / {:.3} / {:.3} | {} |\n",
            r.ecu.name(), r.mu, r.gain,
            w("pulse"), w("rule-based"), w("gain-scheduled"), w("linear"), yes(r.wear_holds),
            q("linear"), q("gain-scheduled"), q("rule-based"), q("pulse"), yes(r.performance_holds),
            pp("none"), pp("rule-based"), pp("pulse"), pp("linear"), pp("gain-scheduled"), yes(r.damps_all)
        );
    }
    // Where each column reproduces, where both do, where neither does.
    let list = |pred: &dyn Fn(&MuKRow) -> bool| {
        let v: Vec<String> = p
            .mu_k
            .iter()
            .filter(|r| pred(r))
            .map(|r| format!("{} μ_{} K = {:.0}", r.ecu.name(), r.mu, r.gain))
            .collect();
        if v.is_empty() {
            "in no setting tried".to_string()
        } else {
            v.join(", ")
        }
    };
    s += &format!(
        "\n- The wear column reproduces: {}.\n- The performance column reproduces: {}.\n- Both at once: {}.\n- Neither: {}.\n\n",
        list(&|r| r.wear_holds),
        list(&|r| r.performance_holds),
        list(&|r| r.wear_holds && r.performance_holds),
        list(&|r| !r.wear_holds && !r.performance_holds),
    );
    s
}

fn speeds(p: &Paper) -> String {
    let mut s = String::from("### The initial speed (the paper does not give it)\n\n");
    s += "Table 4 and the K trend of fig. 20 at several initial speeds (steady cruise at 10 Nm when the scenario gives none). K trend: Spearman's ρ of K = 200…1200 against `shunt_overshoot_pct` (≥ 0.8) and `clutch_slip_rad` (≤ −0.8); ρ on the first-peak overshoot beside it.\n\n";
    s += "| ECU | initial speed [m/s] | K trend | ρ(K, shunt) / ρ(K, slip) / ρ(K, first peak) | wear column | performance column | all damp |\n|---|---:|:-:|---|:-:|:-:|:-:|\n";
    for r in &p.speeds {
        s += &format!(
            "| {} | {} | {} | {:.2} / {:.2} / {:.2} | {} | {} | {} |\n",
            r.ecu.name(),
            speed(r.speed_mps, r.started_mps),
            mark(r.k_trend.holds),
            r.rho.shunt,
            r.rho.slip,
            r.rho.first_peak,
            yes(r.wear_holds),
            yes(r.performance_holds),
            yes(r.damps_all)
        );
    }
    s + "\n"
}

fn stability(p: &Paper) -> String {
    let mut s =
        String::from("### Sampled stability bound and measured chatter (linear, paper ECU)\n\n");
    let Some(st0) = p.stability.first() else {
        return s;
    };
    s += &format!(
        "Sampled loop gain K·n·T/I_c = {:.5}·K: {:.2} at K = 600, 2 at K = {:.0} (beyond it e[k+1] = (1 − K·n·T/I_c)·e[k] diverges). Chatter: `stick_slip_per_s` above {} (the limit-cycle warning's level).\n\n",
        st0.loop_gain_per_k,
        600.0 * st0.loop_gain_per_k,
        st0.bound_k(),
        super::studies::CHATTER_STICK_SLIP_PER_S
    );
    s += "| eq. 36 μ | K | K·n·T/I_c | stick↔slip [1/s] | command reversals [1/s] | first p2p [m/s²] | clutch work [J] |\n|---|---:|---:|---:|---:|---:|---:|\n";
    for st in &p.stability {
        for (k, ss, rev, p2p, w) in &st.sweep {
            s += &format!(
                "| {} | {k:.0} | {:.2} | {ss:.1} | {rev:.1} | {p2p:.3} | {w:.0} |\n",
                st.mu,
                k * st.loop_gain_per_k
            );
        }
    }
    s += "\nMeasured chatter onset: ";
    s += &chatter_onsets(p).join(", ");
    s + &format!(" (sampled bound K = {:.0}).\n\n", st0.bound_k())
}

/// The measured chatter onset of each friction coefficient swept, e.g.
/// `μ_0.3 K = 1400` (or `none swept`).
fn chatter_onsets(p: &Paper) -> Vec<String> {
    p.stability
        .iter()
        .map(|st| {
            format!(
                "μ_{} {}",
                st.mu,
                st.chatter_onset()
                    .map_or("none swept".into(), |k| format!("K = {k:.0}"))
            )
        })
        .collect()
}

fn schedule(p: &Paper) -> String {
    let mut s = String::from("### Readings of eq. 51 (paper ECU)\n\n| reading | sets | clutch work [J] | first p2p [m/s²] | stick↔slip [1/s] | lock-up [s] |\n|---|---|---:|---:|---:|---:|\n");
    for r in &p.schedule {
        s += &format!(
            "| {} | {} | {:.0} | {} | {} | {} |\n",
            r.reading,
            if r.sets.is_empty() {
                "–".into()
            } else {
                format!("`{}`", r.sets.join(" "))
            },
            r.metrics.clutch_work_j,
            f(r.metrics.accel_p2p_first_mps2, 3),
            f(r.metrics.stick_slip_per_s, 1),
            f(r.metrics.lockup_time_s, 2)
        );
    }
    s += "\n**On the simplified model** (eq. 44's rigid driveline, T_t = 0, behind a Coulomb clutch at μ_stick and the engine inertia, eq. 6; an ideal actuator; the rig's ECU code as the paper's ECU; tip-in at 0.5 s from a stuck clutch, 3 s; `rigs/src/paper/simplified.rs`, unit-tested): the slip rate over the last 0.5 s, once a = a_d, against ṡ = (T_f − T_c*)/I_f − n·a_d.\n\n| law | K | slip rate [rad/s²] | closed form [rad/s²] | slip left [rad/s] | clutch work [J] |\n|---|---:|---:|---:|---:|---:|\n";
    for r in &p.simplified {
        s += &format!(
            "| {} | {:.0} | {:.2e} | {:.2e} | {:.2} | {:.0} |\n",
            r.kind.name(),
            r.gain,
            r.slip_rate_rad_s2,
            r.closed_form_rad_s2,
            r.final_slip_rad_s,
            r.clutch_work_j
        );
    }
    s + "\n"
}

/// Where the mode's Table 4 differs from in-process: every figure the
/// verdicts stand on, side by side, and the verdicts that change.
fn differences(p: &Paper) -> String {
    let Some(ip) = &p.table4_inprocess else {
        return String::new();
    };
    let mode = p.mode.name();
    let mut s = format!(
        "## {mode} against in-process\n\nTable 4 ran on the real processes ({mode}) and in-process; the studies are in-process only. The figures above are from the {mode} runs. Each cell: in-process → {mode}.\n\n"
    );
    type Get = fn(&Metrics) -> Option<f64>;
    let metrics: [(&str, Get, usize); 5] = [
        ("accel_p2p_first_mps2", |m| m.accel_p2p_first_mps2, 3),
        ("shunt_overshoot_pct", |m| m.shunt_overshoot_pct, 1),
        ("residual_rms_mps2", |m| m.residual_rms_mps2, 3),
        ("settling_time_s", |m| m.settling_time_s, 2),
        ("clutch_work_j", |m| Some(m.clutch_work_j), 0),
    ];
    s += "| ECU | controller |";
    for (key, _, _) in metrics {
        s += &format!(" `{key}` |");
    }
    s += "\n|---|---|";
    s += &"---:|".repeat(metrics.len());
    s += "\n";
    let (mut compared, mut differ) = (0, 0);
    for (t, r) in p.table4.iter().zip(ip) {
        for (name, _, a) in &t.rows {
            let Some(b) = r.metrics(name) else { continue };
            s += &format!("| {} | {name} |", t.ecu.name());
            for (_, get, prec) in metrics {
                let (x, y) = (get(b), get(&a.metrics));
                compared += 1;
                let same = match (x, y) {
                    (Some(x), Some(y)) => (x - y).abs() <= 1e-9 * x.abs().max(1.0),
                    (None, None) => true,
                    _ => false,
                };
                if same {
                    s += &format!(" {} (same) |", f(x, prec));
                } else {
                    differ += 1;
                    s += &format!(" {} → **{}** |", f(x, prec), f(y, prec));
                }
            }
            s += "\n";
        }
    }
    s += &format!("\n{differ} of {compared} figures differ from in-process.\n");
    let flipped: Vec<String> = p
        .table4
        .iter()
        .zip(ip)
        .flat_map(|(t, r)| {
            t.claims
                .iter()
                .zip(&r.claims)
                .filter(|(a, b)| a.holds != b.holds)
                .map(move |(a, b)| {
                    format!(
                        "- {}: {} — in-process {}, {mode} {}\n",
                        t.ecu.name(),
                        a.claim,
                        mark(b.holds),
                        mark(a.holds)
                    )
                })
        })
        .collect();
    s += "\nVerdicts that differ from in-process: ";
    if flipped.is_empty() {
        s += "none.\n";
    } else {
        s += "\n\n";
        s += &flipped.concat();
    }
    s + "\n"
}

pub fn render(p: &Paper) -> String {
    let mut s = format!(
        "# The paper's section 4, reproduced: {} ({})\n\n",
        p.scenario,
        p.mode.name()
    );
    s += "Written by `rig paper`; every number below was measured by this command. The scenario (by default Badrikouhi & Mashadi's tip-in: 2nd gear, engine torque 10 → 90 Nm in a 0.1 s ramp, fig. 13, at the sixth second, §3.7), the four controllers of §3.4–§4 against `none`, Table 4 (§5) side by side with the measured figures, the claims of §4–§5, and the studies of what the paper leaves open.\n\n";
    s += "**Two ECUs, one flag apart.** The *paper ECU* (`controller.ecu = \"paper\"`) runs each law as §3.7 describes: active from the detected tip-in to the end of the run, no hand-back, no clamp-force floor — the reproduction. The *rig ECU* (the default of `rig run`) adds an activation window, a hand-back to N_0 and a floor, which a HIL rig needs to end a transient with the clutch closed; their share of each controller's wear is measured below.\n\n";
    s += "**Metrics** (on the 15 Hz low-pass-filtered vehicle acceleration, `summary.json` keys): `accel_p2p_first_mps2` the first shuffle oscillation's peak-to-peak, and its reduction against `none` in %; `shunt_overshoot_pct` the peak above the final acceleration while the controller acts (not the hand-back's lock-up bump, `handback_bump_pct`); `residual_rms_mps2` the RMS of (a − a_final) over 0.3–2 s after the event; `settling_time_s` (last exit from ±5 % of the step), also over `none`'s; `clutch_work_j` the clutch's friction work ∫|T·ω_slip| dt (the paper's \"abrasion\"), `clutch_work_handback_j` its part in the hand-back; `shuffle_freq_hz` only where the oscillation is the shuffle (within ±35 % of the driveline's shuffle mode).\n\n";
    s += "## Table 4, side by side\n\nThe paper's ratings (Table 4) next to the measured figures; the ratings are judged on `residual_rms_mps2` (performance) and `clutch_work_j` (wear), lower is better, equal ratings not compared. Table 4's third column, cost and implementation (Good / Good / Fairly good / Fairly good), is not something a simulation measures.\n\n";
    for t in &p.table4 {
        s += &table4(t);
    }
    s += "## Figures\n\n";
    for (file, caption) in &p.figures {
        s += &format!("![{caption}]({file})\n\n*{file}: {caption}.*\n\n");
    }
    s += &claims(p);
    s += "## Studies (in-process)\n\n";
    s += &additions(p);
    s += &mu_k(p);
    s += &speeds(p);
    s += &stability(p);
    s += &schedule(p);
    s += &differences(p);
    s
}

pub fn json(p: &Paper) -> serde_json::Value {
    let t4 = |ts: &[Table4Runs]| {
        ts.iter()
            .map(|t| {
                let none = t.metrics("none");
                json!({
                    "ecu": t.ecu.set(),
                    "controllers": t.rows.iter().map(|(n, _, a)| json!({
                        "controller": n, "metrics": a.metrics, "warnings": a.warnings,
                        "vs_none": {
                            "p2p_reduction_pct": none.and_then(|b| rig_run::claims::p2p_reduction_pct(&a.metrics, b)),
                            "settling_ratio": none.and_then(|b| rig_run::claims::settling_vs_none(&a.metrics, b)),
                        },
                    })).collect::<Vec<_>>(),
                    "claims": t.claims,
                })
            })
            .collect::<Vec<_>>()
    };
    let stability = |st: &super::studies::Stability| {
        json!({
            "eq36_mu": st.mu,
            "loop_gain_per_k": st.loop_gain_per_k,
            "bound_k": st.bound_k(),
            "chatter_onset_k": st.chatter_onset(),
            "sweep": st.sweep.iter().map(|(k, ss, rev, p2p, w)| json!({
                "gain": k, "stick_slip_per_s": ss, "command_reversals_per_s": rev,
                "accel_p2p_first_mps2": p2p, "clutch_work_j": w,
            })).collect::<Vec<_>>(),
        })
    };
    json!({
        "scenario": p.scenario,
        "mode": p.mode.name(),
        "table4": t4(&p.table4),
        "table4_inprocess": p.table4_inprocess.as_deref().map(t4),
        "stability_claim": p.stability_claim,
        "figures": p.figures.iter().map(|(f, _)| f).collect::<Vec<_>>(),
        "additions": p.additions.iter().map(|a| json!({
            "controller": a.controller, "rig_j": a.rig_j, "window_j": a.window_j,
            "handback_j": a.handback_j, "rig_no_floor_j": a.rig_no_floor_j, "paper_j": a.paper_j,
            "paper_after_window_j": a.paper_after_window_j, "window_s": a.window_s,
        })).collect::<Vec<_>>(),
        "stability": p.stability.iter().map(stability).collect::<Vec<_>>(),
        "mu_k": p.mu_k.iter().map(|r| json!({
            "ecu": r.ecu.set(), "eq36_mu": r.mu, "gain": r.gain,
            "clutch_work_j": r.metrics.iter().map(|(n, m)| (n.clone(), json!(m.clutch_work_j))).collect::<serde_json::Map<_, _>>(),
            "wear_holds": r.wear_holds, "performance_holds": r.performance_holds, "damps_all": r.damps_all,
        })).collect::<Vec<_>>(),
        "speeds": p.speeds.iter().map(|r| json!({
            "ecu": r.ecu.set(), "initial_speed_mps": r.started_mps, "k_trend": r.k_trend,
            "wear_holds": r.wear_holds, "performance_holds": r.performance_holds, "damps_all": r.damps_all,
        })).collect::<Vec<_>>(),
        "schedule_readings": p.schedule.iter().map(|r| json!({
            "reading": r.reading, "sets": r.sets, "clutch_work_j": r.metrics.clutch_work_j,
            "stick_slip_per_s": r.metrics.stick_slip_per_s,
        })).collect::<Vec<_>>(),
        "simplified": p.simplified.iter().map(|r| json!({
            "controller": r.kind.name(), "gain": r.gain, "slip_rate_rad_s2": r.slip_rate_rad_s2,
            "closed_form_rad_s2": r.closed_form_rad_s2, "final_slip_rad_s": r.final_slip_rad_s,
            "clutch_work_j": r.clutch_work_j,
        })).collect::<Vec<_>>(),
    })
}
