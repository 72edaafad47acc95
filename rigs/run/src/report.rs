//! Formatting only: the tables of `rig compare` (paper Table 4 with
//! numbers) and `rig sweep` (fig. 20), the claims, a run's human summary.
//! The command handlers live in `cli`.

use serde_json::json;

use crate::claims::Claim;
use crate::metrics::{Analysis, Metrics};
use std::path::Path;

use crate::summary::Summary;

fn f(v: Option<f64>, prec: usize) -> String {
    v.map_or("–".into(), |x| format!("{x:.prec$}"))
}

/// Paper Table 4, with measured numbers instead of words.
pub fn compare_markdown(scenario: &str, mode: &str, rows: &[(String, &Analysis)]) -> String {
    let mut s = format!("# {scenario}: controllers compared ({mode})\n\n");
    s += "Acceleration metrics on the 15 Hz low-pass-filtered vehicle acceleration; wear over the whole run \
          (work split into the active phase and the hand-back); lock-up: event → clutch stuck for good. \
          shunt: peak over the controller's active phase (`shunt_overshoot_pct`, not the hand-back's bump); \
          first-peak overshoot: the first extremum, whichever phase it falls in (`accel_overshoot_pct`); \
          residual RMS: (a − a_final) over 0.3–2 s after the event; vs none: first p2p reduction [%] and settling over none's.\n\n";
    s += "| controller | first p2p [m/s²] | p2p vs none [%] | shunt [%] | first-peak overshoot [%] | residual RMS [m/s²] | max jerk [m/s³] | shuffle [Hz] | settling [s] | settling / none | to 90 % [s] | clutch work [J] | active / hand-back [J] | slip angle [rad] | max slip [rad/s] | lock-up [s] | final slip [rad/s] | warnings |\n";
    s += "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|\n";
    let none = rows
        .iter()
        .find(|(n, _)| n == "none")
        .map(|(_, a)| &a.metrics);
    for (name, a) in rows {
        let m = &a.metrics;
        let red = none.and_then(|b| crate::claims::p2p_reduction_pct(m, b));
        let rel = none.and_then(|b| crate::claims::settling_vs_none(m, b));
        let warnings = if a.warnings.is_empty() {
            "–".to_string()
        } else {
            a.warnings
                .iter()
                .map(|w| w.kind.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        };
        s += &format!(
            "| {name} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {:.1} | {} / {} | {:.2} | {:.1} | {} | {} | {warnings} |\n",
            f(m.accel_p2p_first_mps2, 3), f(red, 0), f(m.shunt_overshoot_pct, 1), f(m.accel_overshoot_pct, 1),
            f(m.residual_rms_mps2, 3), f(m.jerk_max_mps3, 1), f(m.shuffle_freq_hz, 2),
            f(m.settling_time_s, 2), f(rel, 2), f(m.time_to_90pct_s, 3), m.clutch_work_j, f(m.clutch_work_active_j, 0), f(m.clutch_work_handback_j, 0),
            m.clutch_slip_rad, m.max_slip_speed_rad_s, f(m.lockup_time_s, 2), f(m.final_slip_rad_s, 2)
        );
    }
    let warned: Vec<String> = rows
        .iter()
        .flat_map(|(name, a)| {
            a.warnings
                .iter()
                .map(move |w| format!("- **{name}** `{}`: {}\n", w.kind, w.detail))
        })
        .collect();
    if !warned.is_empty() {
        s += "\nWarnings:\n\n";
        s += &warned.concat();
    }
    s
}

/// The claims section of `rig compare`.
pub fn claims_markdown(claims: &[Claim]) -> String {
    let mut s = String::from("\n## The paper's claims, measured\n\n");
    for c in claims {
        let mark = match c.holds {
            Some(true) => "✓",
            Some(false) => "✗",
            None => "–",
        };
        s += &format!(
            "- {mark} {} ({}; metric `{}`): {}\n",
            c.claim, c.source, c.metric, c.evidence
        );
    }
    s
}

pub fn compare_json(
    scenario: &str,
    mode: &str,
    rows: &[(String, &Analysis)],
    claims: &[Claim],
) -> serde_json::Value {
    json!({
        "scenario": scenario,
        "mode": mode,
        "controllers": rows.iter().map(|(n, a)| {
            let none = rows.iter().find(|(n, _)| n == "none").map(|(_, a)| &a.metrics);
            json!({"controller": n, "metrics": a.metrics, "warnings": a.warnings,
                   "vs_none": {
                       "p2p_reduction_pct": none.and_then(|b| crate::claims::p2p_reduction_pct(&a.metrics, b)),
                       "settling_ratio": none.and_then(|b| crate::claims::settling_vs_none(&a.metrics, b)),
                   }})
        }).collect::<Vec<_>>(),
        "claims": claims,
    })
}

pub fn sweep_json(
    scenario: &str,
    controller: &str,
    key: &str,
    mode: &str,
    points: &[(f64, &Metrics)],
) -> serde_json::Value {
    json!({
        "scenario": scenario, "controller": controller, "param": key, "mode": mode,
        "points": points.iter().map(|(v, m)| json!({"value": v, "metrics": m})).collect::<Vec<_>>(),
    })
}

pub fn sweep_markdown(
    scenario: &str,
    controller: &str,
    key: &str,
    points: &[(f64, &Metrics)],
) -> String {
    let mut s = format!("# {scenario} / {controller}: sweep of {key}\n\n");
    s += &format!("| {key} | first p2p [m/s²] | shunt [%] | first-peak overshoot [%] | residual RMS [m/s²] | settling [s] | clutch work [J] | slip angle [rad] | max slip [rad/s] |\n");
    s += "|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n";
    for (v, m) in points {
        s += &format!(
            "| {v} | {} | {} | {} | {} | {} | {:.1} | {:.2} | {:.1} |\n",
            f(m.accel_p2p_first_mps2, 3),
            f(m.shunt_overshoot_pct, 1),
            f(m.accel_overshoot_pct, 1),
            f(m.residual_rms_mps2, 3),
            f(m.settling_time_s, 2),
            m.clutch_work_j,
            m.clutch_slip_rad,
            m.max_slip_speed_rad_s
        );
    }
    s
}

fn fmt_opt(v: Option<f64>, prec: usize) -> String {
    v.map_or("-".into(), |x| format!("{x:.prec$}"))
}

/// The human summary of one run, printed after it.
pub fn print_run_summary(s: &Summary, dir: &Path) {
    let m = &s.metrics;
    println!(
        "{} / {} / {}: {} in {:.2} s wall",
        s.scenario, s.controller, s.mode, s.outcome, s.wall_s
    );
    println!(
        "  accel: first p2p {} m/s², shunt {} % (first peak {} %), residual RMS {} m/s², max jerk {} m/s³, shuffle {} Hz, settling {} s, delay {} s",
        fmt_opt(m.accel_p2p_first_mps2, 3), fmt_opt(m.shunt_overshoot_pct, 1), fmt_opt(m.accel_overshoot_pct, 1),
        fmt_opt(m.residual_rms_mps2, 3), fmt_opt(m.jerk_max_mps3, 1),
        fmt_opt(m.shuffle_freq_hz, 2), fmt_opt(m.settling_time_s, 2), fmt_opt(m.response_delay_s, 3)
    );
    println!(
        "  clutch wear: work {:.1} J, slip {:.2} rad, max slip {:.1} rad/s",
        m.clutch_work_j, m.clutch_slip_rad, m.max_slip_speed_rad_s
    );
    if let Some(t) = &s.timing {
        for (name, p) in [
            ("plant", &t.plant),
            ("actuator", &t.actuator),
            ("controller", &t.controller),
        ] {
            if let Some(p) = p {
                println!(
                    "  {name:<10} cycles {:>6}  misses {:>3} (max run {})  wake-late p99 {:>7.1} µs max {:>8.1} µs  exec p99 {:>6.1} µs",
                    p.cycles, p.deadline_misses, p.max_consecutive_misses, p.wake_late_us.p99, p.wake_late_us.max, p.exec_us.p99
                );
            }
        }
        if let Some(e) = &t.e2e_latency_us {
            println!(
                "  sensor→actuation latency p50 {:.1} µs  p99 {:.1} µs  max {:.1} µs",
                e.p50, e.p99, e.max
            );
        }
        for l in crate::links::describe(&t.links.to_map()) {
            println!("  link {l}");
        }
    }
    if let (Some(r), Some(l)) = (m.ecu_repeated_samples, m.ecu_late_samples) {
        println!(
            "  clutch: work active {} J / hand-back {} J, lock-up {} s after the event, final slip {} rad/s, engine flare {} rad/s; ECU samples repeated {r}, late {l}",
            fmt_opt(m.clutch_work_active_j, 1), fmt_opt(m.clutch_work_handback_j, 1), fmt_opt(m.lockup_time_s, 2),
            fmt_opt(m.final_slip_rad_s, 2), fmt_opt(m.engine_flare_rad_s, 1)
        );
    }
    if s.warnings.is_empty() {
        println!("  warnings: none");
    }
    for w in &s.warnings {
        println!("  WARNING {}: {}", w.kind, w.detail);
    }
    println!(
        "  trace: {} samples, {} dropped; faults: {}",
        s.trace.samples,
        s.trace.dropped,
        s.faults.len()
    );
    for (name, t) in s.trace.topics.iter().filter(|(_, t)| t.dropped > 0) {
        println!(
            "    {name}: sent {}, logged {}, dropped {}",
            t.sent, t.logged, t.dropped
        );
    }
    for f in &s.faults {
        println!("    t={:.3} s {} {} {}", f.t_s, f.process, f.kind, f.detail);
    }
    if let Some(l) = &s.trace.live {
        println!(
            "  live: {} to {}: {} messages sent, {} not sent ({} dropped, {} after the viewer left)",
            l.end, l.url, l.sent, l.not_sent(), l.dropped, l.undelivered
        );
    }
    println!("  written to {}", dir.display());
}
