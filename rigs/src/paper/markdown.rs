//! `paper.md` and `paper.json`: formatting only, every number from the runs.

use serde_json::json;

use super::studies::{EcuChoice, Table4Runs};
use super::Paper;
use crate::claims::{Claim, TABLE4};
use crate::metrics::Metrics;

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
        None => format!("{started:.1} (scenario's)"),
    }
}

/// Table 4 on one ECU, the paper's ratings beside the measured figures.
fn table4(t: &Table4Runs) -> String {
    let none = t.metrics("none");
    let mut s = format!("### {} (`{}`)\n\n", t.ecu.name(), t.ecu.set());
    s += "| controller | paper: performance | residual RMS [m/s²] | first p2p [m/s²] (vs none) | shunt [%] | settling [s] (/ none) | paper: clutch wear | clutch work [J] | of it in the hand-back [J] | lock-up [s] | warnings |\n";
    s += "|---|---|---:|---:|---:|---:|---|---:|---:|---:|---|\n";
    for (name, _, a) in &t.rows {
        let m = &a.metrics;
        let (perf, wear) = TABLE4
            .iter()
            .find(|r| r.0 == name)
            .map_or(("(baseline)", "(baseline)"), |r| (r.1, r.2));
        let red = none.and_then(|b| crate::claims::p2p_reduction_pct(m, b));
        let rel = none.and_then(|b| crate::claims::settling_vs_none(m, b));
        let warnings: Vec<&str> = a.warnings.iter().map(|w| w.kind.as_str()).collect();
        s += &format!(
            "| {name} | {perf} | {} | {} ({}) | {} | {} ({}) | {wear} | {:.0} | {} | {} | {} |\n",
            f(m.residual_rms_mps2, 3),
            f(m.accel_p2p_first_mps2, 3),
            red.map_or("–".into(), |r| format!("{r:+.0} %")),
            f(m.shunt_overshoot_pct, 1),
            f(m.settling_time_s, 2),
            f(rel, 2),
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

/// The measured reason for a claim that does not hold, from the studies.
fn reason(p: &Paper, t: &Table4Runs, c: &Claim) -> Option<String> {
    if c.holds != Some(false) {
        return None;
    }
    let m = |n: &str| t.metrics(n);
    let cl = c.claim.as_str();
    let cells = |pred: &dyn Fn(&super::studies::MuKRow) -> bool| {
        let v: Vec<String> = p
            .mu_k
            .iter()
            .filter(|r| r.ecu == t.ecu && pred(r))
            .map(|r| format!("μ_{} K = {:.0}", r.mu, r.gain))
            .collect();
        if v.is_empty() {
            "no cell of the μ × K study".into()
        } else {
            v.join(", ")
        }
    };
    if cl.contains("damps the shuffle") {
        return Some(format!(
            "a controller's first p2p is not below none's (above); on this ECU damping holds in: {}",
            cells(&|r| r.damps_all)
        ));
    }
    if cl.contains("(by settling)") {
        let rows: Vec<String> = ["none", "rule-based", "pulse", "linear"]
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
        return Some(format!(
            "settling (last exit from ±5 % of the step) mostly measures when the clutch locks up, which the ECU's ending sets, not the damping: {}",
            rows.join("; ")
        ));
    }
    if cl.contains("(by first peak-to-peak)") {
        return Some(format!(
            "at K = 600 the I-type lets the first shunt through before its integrator has pulled the torque down (linear's shunt {} % of the step vs rule-based {} %, pulse {} %); it damps what follows (residual RMS {} m/s²)",
            f(m("linear").and_then(|x| x.shunt_overshoot_pct), 1),
            f(m("rule-based").and_then(|x| x.shunt_overshoot_pct), 1),
            f(m("pulse").and_then(|x| x.shunt_overshoot_pct), 1),
            f(m("linear").and_then(|x| x.residual_rms_mps2), 3),
        ));
    }
    if cl.starts_with("Table 4 'Performance'") {
        return Some(format!(
            "the measured order differs (above); on this ECU the column reproduces in: {}",
            cells(&|r| r.performance_holds)
        ));
    }
    if cl.starts_with("Table 4 'Clutch wear'") {
        let share: Vec<String> = p
            .additions
            .iter()
            .map(|a| match t.ecu {
                EcuChoice::Rig => format!(
                    "{} {:.0} % of {:.0} J in the hand-back",
                    a.controller,
                    100.0 * a.handback_j / a.rig_j.max(1e-9),
                    a.rig_j
                ),
                EcuChoice::Paper => format!(
                    "{} {:.0} J, slipping {} rad/s at the end",
                    a.controller,
                    a.paper_j,
                    f(a.paper_final_slip_rad_s, 1)
                ),
            })
            .collect();
        return Some(format!(
            "{}; eq. 36 on μ_stick makes a sliding clutch pass less than the torque it must carry, so rule-based and pulse slip on. On this ECU the wear column reproduces in: {}; both columns at once in: {}",
            share.join(", "),
            cells(&|r| r.wear_holds),
            cells(&|r| r.wear_holds && r.performance_holds)
        ));
    }
    if cl.contains("pulse has the least") {
        return p.pulse.as_ref().map(|w| {
            format!(
                "not the pulsing: with N′ = 0 pulse still does {:.0} J (as written {:.0} J, rig ECU). N_ave comes from eq. 36 with μ_stick = {:.2}, but a sliding clutch passes μ(ω)/μ_stick = {:.3} of that at the end of the active phase, so the slip grows from {:.1} to {:.1} rad/s and closes only in the hand-back; with eq. 36 on μ_slip pulse does {} J (μ × K study)",
                w.no_pulse_j,
                w.pulse_j,
                w.mu_stick,
                w.mu_ratio_end,
                w.slip_start_rad_s,
                w.slip_end_rad_s,
                p.mu_k
                    .iter()
                    .find(|r| r.ecu == EcuChoice::Rig && r.mu == "slip")
                    .and_then(|r| r.get("pulse"))
                    .map_or("–".into(), |m| format!("{:.0}", m.clutch_work_j))
            )
        });
    }
    if cl.contains("larger K") {
        let rhos: Vec<String> = p
            .speeds
            .iter()
            .filter(|r| r.ecu == t.ecu)
            .map(|r| {
                format!(
                    "{} m/s: {}",
                    speed(r.speed_mps, r.started_mps),
                    r.k_trend
                        .evidence
                        .split(';')
                        .next()
                        .unwrap_or_default()
                )
            })
            .collect();
        return Some(format!(
            "the trend depends on the initial speed, which the paper does not give: {}",
            rhos.join("; ")
        ));
    }
    if cl.contains("about halves") {
        let lin = p.simplified.iter().map(|r| format!("K = {:.0}: {:.2e}", r.gain, r.slip_rate_rad_s2));
        let lockup = m("gain-scheduled").and_then(|x| x.lockup_time_s);
        let k_at = lockup.map(|l| 600.0 + 600.0 * (l - 0.3).max(0.0));
        let readings: Vec<String> = p
            .schedule
            .iter()
            .map(|r| format!("{} {:.0} J", r.reading, r.metrics.clutch_work_j))
            .collect();
        return Some(format!(
            "once a = a_d the slip rate is ṡ = (T_f − T_c*)/I_f − n·a_d (eqs. 6, 41, 44): no K in it — on the simplified model under the I-type law it is {} rad/s² (closed form {:.2e}; unit-tested), so eq. 51's larger K later has nothing to act on: the transient sets the slip and the wear. Here the clutch locks up {} s after the event, where eq. 51 gives K = {} (if t counts from the activation). Readings that raise K sooner (paper's ECU): {}; they pass the sampled stability bound K·n·T/I_c = 2 at K = {:.0} or chatter first. The paper's \"halves\" compares fig. 19c with fig. 22d, which its own caption calls the clamp-force panel (22c is the wear)",
            lin.collect::<Vec<_>>().join(", "),
            p.simplified.first().map_or(f64::NAN, |r| r.closed_form_rad_s2),
            f(lockup, 2),
            f(k_at, 0),
            readings.join("; "),
            p.stability.bound_k()
        ));
    }
    None
}

/// Every claim, both ECUs, with the reason where it fails.
fn claims(p: &Paper) -> String {
    let mut s = String::from("## The claims of §4–§5\n\n");
    s += "Each verdict names the `summary.json` metric it stands on; ✗ comes with the measured reason (from the studies below).\n\n";
    let (paper, rig) = (&p.table4[0], &p.table4[1]);
    for (i, c) in paper.claims.iter().enumerate() {
        s += &format!("### {} ({}; metric `{}`)\n\n", c.claim, c.source, c.metric);
        for t in [paper, rig] {
            if let Some(c) = t.claims.get(i) {
                s += &format!("- {} **{}**: {}\n", mark(c.holds), t.ecu.name(), c.evidence);
                if let Some(r) = reason(p, t, c) {
                    s += &format!("  - why (measured): {r}\n");
                }
            }
        }
        s += "\n";
    }
    // §3.6, eq. 50: the I-type is stable for any positive K.
    let st = &p.stability;
    let onset = st.chatter_onset();
    s += "### the I-type loop is stable for any K > 0 (§3.6, eq. 50; metric `stick_slip_per_s`, and the sampled loop gain K·n·T/I_c)\n\n";
    s += &format!(
        "- {} **paper ECU**: eq. 50 holds in continuous time; the ECU samples every T = {:.3} s, where the loop e[k+1] = (1 − K·n·T/I_c)·e[k] (n = {:.2}, I_c = {:.1} kg·m²) has the gain {:.2} at K = 600 and is unstable beyond K·n·T/I_c = 2, i.e. K = {:.0}. Measured chatter (more than {} stick↔slip transitions per second while active): {}\n\n",
        yes(onset.is_none()),
        st.period_s,
        st.ratio,
        st.lumped_inertia,
        600.0 * st.loop_gain_per_k,
        st.bound_k(),
        super::studies::CHATTER_STICK_SLIP_PER_S,
        onset.map_or("none up to the largest K swept".into(), |k| format!("from K = {k:.0} (below the sampled bound: the clutch's stick–slip switching, not the sampling, limits K)"))
    );
    s
}

fn additions(p: &Paper) -> String {
    let mut s = String::from("### The rig's additions and their share of each controller's wear\n\n");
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
        let q = |c: &str| r.get(c).and_then(|m| m.residual_rms_mps2).unwrap_or(f64::NAN);
        let pp = |c: &str| r.get(c).and_then(|m| m.accel_p2p_first_mps2).unwrap_or(f64::NAN);
        s += &format!(
            "| {} | {} | {:.0} | {:.0} / {:.0} / {:.0} / {:.0} | {} | {:.3} / {:.3} / {:.3} / {:.3} | {} | {:.3} / {:.3} / {:.3} / {:.3} / {:.3} | {} |\n",
            r.ecu.name(), r.mu, r.gain,
            w("pulse"), w("rule-based"), w("gain-scheduled"), w("linear"), yes(r.wear_holds),
            q("linear"), q("gain-scheduled"), q("rule-based"), q("pulse"), yes(r.performance_holds),
            pp("none"), pp("rule-based"), pp("pulse"), pp("linear"), pp("gain-scheduled"), yes(r.damps_all)
        );
    }
    let both: Vec<String> = p
        .mu_k
        .iter()
        .filter(|r| r.wear_holds && r.performance_holds)
        .map(|r| format!("{} μ_{} K = {:.0}", r.ecu.name(), r.mu, r.gain))
        .collect();
    s += &format!(
        "\nBoth Table 4 columns at once: {}.\n\n",
        if both.is_empty() {
            "in no setting tried".to_string()
        } else {
            both.join(", ")
        }
    );
    s
}

fn speeds(p: &Paper) -> String {
    let mut s = String::from("### The initial speed (the paper does not give it)\n\n");
    s += "| ECU | initial speed [m/s] | K trend (shunt_overshoot_pct, clutch_slip_rad over K = 200…1200) | wear column | performance column | all damp |\n|---|---:|---|:-:|:-:|:-:|\n";
    for r in &p.speeds {
        s += &format!(
            "| {} | {} | {} {} | {} | {} | {} |\n",
            r.ecu.name(),
            speed(r.speed_mps, r.started_mps),
            mark(r.k_trend.holds),
            r.k_trend.evidence.split(';').take(2).collect::<Vec<_>>().join(";"),
            yes(r.wear_holds),
            yes(r.performance_holds),
            yes(r.damps_all)
        );
    }
    s + "\n"
}

fn stability(p: &Paper) -> String {
    let st = &p.stability;
    let mut s = String::from("### Sampled stability bound and measured chatter (linear, paper ECU)\n\n");
    s += &format!(
        "K·n·T/I_c = {:.5}·K: {:.2} at K = 600, 2 at K = {:.0}. Chatter: `stick_slip_per_s` above {}.\n\n",
        st.loop_gain_per_k,
        600.0 * st.loop_gain_per_k,
        st.bound_k(),
        super::studies::CHATTER_STICK_SLIP_PER_S
    );
    s += "| K | K·n·T/I_c | stick↔slip [1/s] | command reversals [1/s] | first p2p [m/s²] | clutch work [J] |\n|---:|---:|---:|---:|---:|---:|\n";
    for (k, ss, rev, p2p, w) in &st.sweep {
        s += &format!(
            "| {k:.0} | {:.2} | {ss:.1} | {rev:.1} | {p2p:.3} | {w:.0} |\n",
            k * st.loop_gain_per_k
        );
    }
    s + "\n"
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
    s += "\n**On the simplified model** (eq. 44's rigid driveline behind a slipping clutch, the rig's ECU code, paper's ECU; `rigs/src/paper/simplified.rs`, unit-tested): the slip rate once a = a_d.\n\n| law | K | slip rate [rad/s²] | closed form [rad/s²] | slip left [rad/s] | clutch work [J] |\n|---|---:|---:|---:|---:|---:|\n";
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

/// Where the mode's Table 4 differs from in-process.
fn differences(p: &Paper) -> String {
    let Some(ip) = &p.table4_inprocess else {
        return String::new();
    };
    let mut s = format!(
        "## {} against in-process\n\nTable 4 ran on the real processes ({}); the studies are in-process. Figures above are from the {} runs.\n\n",
        p.mode.name(),
        p.mode.name(),
        p.mode.name()
    );
    s += "| ECU | controller | metric | in-process | this mode | difference |\n|---|---|---|---:|---:|---:|\n";
    type Get = fn(&Metrics) -> Option<f64>;
    let metrics: [(&str, Get); 5] = [
        ("accel_p2p_first_mps2", |m| m.accel_p2p_first_mps2),
        ("shunt_overshoot_pct", |m| m.shunt_overshoot_pct),
        ("residual_rms_mps2", |m| m.residual_rms_mps2),
        ("settling_time_s", |m| m.settling_time_s),
        ("clutch_work_j", |m| Some(m.clutch_work_j)),
    ];
    for (t, r) in p.table4.iter().zip(ip) {
        for (name, _, a) in &t.rows {
            let Some(b) = r.metrics(name) else { continue };
            for (key, get) in metrics {
                let (x, y) = (get(b), get(&a.metrics));
                let diff = match (x, y) {
                    (Some(x), Some(y)) => format!("{:+.3}", y - x),
                    _ => "–".into(),
                };
                s += &format!(
                    "| {} | {name} | `{key}` | {} | {} | {diff} |\n",
                    t.ecu.name(),
                    f(x, 3),
                    f(y, 3)
                );
            }
        }
    }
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
                        "- {}: {} — in-process {}, {} {}\n",
                        t.ecu.name(),
                        a.claim,
                        mark(b.holds),
                        p.mode.name(),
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
    s += "Written by `rig paper`; every number below was measured by this command. Badrikouhi & Mashadi's tip-in (§3.7: 10 → 90 Nm at t = 6 s, 2nd gear), the four controllers of §3.4–§4 against `none`, Table 4 (§5) side by side with the measured figures, the claims of §4–§5, and the studies of what the paper leaves open.\n\n";
    s += "**Two ECUs, one flag apart.** The *paper ECU* (`controller.ecu = \"paper\"`) runs each law as §3.7 describes: active from the detected tip-in to the end of the run, no hand-back, no clamp-force floor — the reproduction. The *rig ECU* (the default of `rig run`) adds an activation window, a hand-back to N_0 and a floor, which a HIL rig needs to end a transient with the clutch closed; their share of each controller's wear is measured below.\n\n";
    s += "**Metrics** (on the 15 Hz low-pass-filtered vehicle acceleration, `summary.json` keys): `accel_p2p_first_mps2` the first shuffle oscillation's peak-to-peak, and its reduction against `none` in %; `shunt_overshoot_pct` the peak above the final acceleration while the controller acts (not the hand-back's lock-up bump, `handback_bump_pct`); `residual_rms_mps2` the RMS of (a − a_final) over 0.3–2 s after the event; `settling_time_s` (last exit from ±5 % of the step), also over `none`'s; `clutch_work_j` the clutch's friction work ∫|T·ω_slip| dt (the paper's \"abrasion\"), `clutch_work_handback_j` its part in the hand-back; `shuffle_freq_hz` only where the oscillation is the shuffle (within ±35 % of the driveline's shuffle mode).\n\n";
    s += "## Table 4, side by side\n\nThe paper's ratings (Table 4) next to the measured figures; the ratings are judged on `residual_rms_mps2` (performance) and `clutch_work_j` (wear), lower is better, equal ratings not compared.\n\n";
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
                json!({
                    "ecu": t.ecu.set(),
                    "controllers": t.rows.iter().map(|(n, _, a)| json!({"controller": n, "metrics": a.metrics, "warnings": a.warnings})).collect::<Vec<_>>(),
                    "claims": t.claims,
                })
            })
            .collect::<Vec<_>>()
    };
    json!({
        "scenario": p.scenario,
        "mode": p.mode.name(),
        "table4": t4(&p.table4),
        "table4_inprocess": p.table4_inprocess.as_deref().map(t4),
        "figures": p.figures.iter().map(|(f, _)| f).collect::<Vec<_>>(),
        "stability": {
            "loop_gain_per_k": p.stability.loop_gain_per_k,
            "bound_k": p.stability.bound_k(),
            "chatter_onset_k": p.stability.chatter_onset(),
        },
        "mu_k": p.mu_k.iter().map(|r| json!({
            "ecu": r.ecu.set(), "eq36_mu": r.mu, "gain": r.gain,
            "wear_holds": r.wear_holds, "performance_holds": r.performance_holds, "damps_all": r.damps_all,
        })).collect::<Vec<_>>(),
    })
}
