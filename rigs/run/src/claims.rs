//! The paper's claims (§3–5, Table 4), checked on measured numbers: each
//! claim is ✓ or ✗ with the figures that decide it, or "not evaluated" when
//! the comparison lacks a controller it needs.

use serde::Serialize;

use crate::metrics::{Analysis, Metrics};
use crate::spec::RunSpec;

/// The paper's four controllers (claims are about these, as written).
pub const PAPER_CONTROLLERS: [&str; 4] = ["rule-based", "pulse", "linear", "gain-scheduled"];
/// Gains of the K-trend sweep (paper fig. 20 spans this range).
pub const K_SWEEP: [f64; 6] = [200.0, 400.0, 600.0, 800.0, 1000.0, 1200.0];
/// "About halves": the gain schedule's wear over constant K's in this range.
pub const HALVES_RANGE: (f64, f64) = (0.35, 0.65);
/// A trend holds when Spearman's rank correlation is at least this strong.
pub const TREND_RHO: f64 = 0.8;

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Claim {
    /// What the paper says, short.
    pub claim: String,
    /// Where it says it.
    pub source: String,
    /// The metric (`summary.json` key) the verdict stands on.
    pub metric: String,
    /// `Some(true)` reproduced, `Some(false)` not, `None` not evaluated.
    pub holds: Option<bool>,
    /// The numbers that decide it.
    pub evidence: String,
}

fn find<'a>(rows: &'a [(String, &Analysis)], name: &str) -> Option<&'a Metrics> {
    rows.iter()
        .find(|(n, _)| n == name)
        .map(|(_, a)| &a.metrics)
}

fn missing(claim: &str, source: &str, need: &str) -> Claim {
    Claim {
        claim: claim.into(),
        source: source.into(),
        metric: String::new(),
        holds: None,
        evidence: format!("not evaluated: needs {need} in --controllers"),
    }
}

/// Spearman's rank correlation (no ties expected in swept gains).
pub fn spearman(x: &[f64], y: &[f64]) -> f64 {
    fn ranks(v: &[f64]) -> Vec<f64> {
        let mut idx: Vec<usize> = (0..v.len()).collect();
        idx.sort_by(|&a, &b| v[a].total_cmp(&v[b]));
        let mut r = vec![0.0; v.len()];
        for (rank, &i) in idx.iter().enumerate() {
            r[i] = rank as f64;
        }
        r
    }
    let (rx, ry) = (ranks(x), ranks(y));
    let n = x.len() as f64;
    let d2: f64 = rx.iter().zip(&ry).map(|(a, b)| (a - b).powi(2)).sum();
    1.0 - 6.0 * d2 / (n * (n * n - 1.0))
}

/// The K trend of fig. 20 over [`K_SWEEP`] (linear controller, in-process,
/// the comparison's scenario and `--set`s): each K with its metrics.
pub fn k_sweep(scenario: &str, sets: &[String]) -> anyhow::Result<Vec<(f64, Metrics)>> {
    let specs: Vec<RunSpec> = K_SWEEP
        .iter()
        .map(|&k| {
            let mut s = sets.to_vec();
            s.push(format!("controller.gain={k}"));
            RunSpec::resolve(scenario, Some("linear"), &s)
        })
        .collect::<Result<_, _>>()?;
    let runs = crate::inprocess::analyse_many(&specs)?;
    Ok(K_SWEEP
        .iter()
        .copied()
        .zip(runs.into_iter().map(|a| a.metrics))
        .collect())
}

/// First peak-to-peak reduction against `none` [%] (positive: less than `none`).
pub fn p2p_reduction_pct(m: &Metrics, none: &Metrics) -> Option<f64> {
    let (p, b) = (m.accel_p2p_first_mps2?, none.accel_p2p_first_mps2?);
    (b > 0.0).then(|| 100.0 * (1.0 - p / b))
}

/// Settling time over `none`'s (below 1: settles sooner than `none`).
pub fn settling_vs_none(m: &Metrics, none: &Metrics) -> Option<f64> {
    let (t, b) = (m.settling_time_s?, none.settling_time_s?);
    (b > 0.0).then(|| t / b)
}

/// Table 4 (§5), as the paper rates each controller: (controller,
/// performance, clutch wear).
pub const TABLE4: [(&str, &str, &str); 4] = [
    ("rule-based", "Moderate", "Moderate"),
    ("pulse", "Poor", "Very good"),
    ("linear", "Good", "Poor"),
    ("gain-scheduled", "Good", "Moderate"),
];

/// Rank of a Table 4 word (higher is better).
fn rating_rank(word: &str) -> u8 {
    match word {
        "Poor" => 0,
        "Moderate" => 1,
        "Good" => 2,
        _ => 3, // "Very good"
    }
}

/// Whether the measured values (lower is better) put the controllers in the
/// order of their Table 4 ratings: every controller rated better than
/// another measures strictly lower; equal ratings are not compared.
pub fn follows_ratings(rated: &[(&str, &str, f64)]) -> bool {
    rated.iter().all(|(_, ra, va)| {
        rated
            .iter()
            .all(|(_, rb, vb)| rating_rank(ra) <= rating_rank(rb) || va < vb)
    })
}

/// The measured order, best (lowest) first: "pulse 49 < rule-based 145 < …".
pub fn measured_order(vals: &[(&str, f64)], unit: &str, prec: usize) -> String {
    let mut v = vals.to_vec();
    v.sort_by(|a, b| a.1.total_cmp(&b.1));
    v.iter()
        .map(|(n, x)| format!("{n} {x:.prec$}{unit}"))
        .collect::<Vec<_>>()
        .join(" < ")
}

/// A Table 4 column, judged on one metric (lower is better): holds when the
/// measured values follow the paper's ratings.
fn table4_column(
    rows: &[(String, &Analysis)],
    column: usize,
    metric: &str,
    value: impl Fn(&Metrics) -> Option<f64>,
    unit: &str,
    prec: usize,
) -> Claim {
    let what = if column == 1 {
        "performance"
    } else {
        "clutch wear"
    };
    let claim = format!(
        "Table 4 '{}' column: {}",
        if column == 1 {
            "Performance"
        } else {
            "Clutch wear"
        },
        TABLE4
            .iter()
            .map(|r| format!("{} {}", r.0, if column == 1 { r.1 } else { r.2 }))
            .collect::<Vec<_>>()
            .join(", ")
    );
    let mut rated = Vec::new();
    for (name, perf, wear) in TABLE4 {
        match find(rows, name).and_then(&value) {
            Some(v) => rated.push((name, if column == 1 { perf } else { wear }, v)),
            None => {
                return Claim {
                    metric: metric.into(),
                    ..missing(
                        &claim,
                        "§5, Table 4",
                        "rule-based, pulse, linear and gain-scheduled",
                    )
                }
            }
        }
    }
    let vals: Vec<(&str, f64)> = rated.iter().map(|r| (r.0, r.2)).collect();
    Claim {
        claim,
        source: "§5, Table 4".into(),
        metric: metric.into(),
        holds: Some(follows_ratings(&rated)),
        evidence: format!(
            "{what} by {metric}, measured (lower is better): {}",
            measured_order(&vals, unit, prec)
        ),
    }
}

/// Evaluate every claim on the compared rows (and the K sweep).
pub fn evaluate(
    scenario: &str,
    sets: &[String],
    rows: &[(String, &Analysis)],
) -> anyhow::Result<Vec<Claim>> {
    let mut out = damps_claim(rows);
    out.extend(best_response_claims(rows));
    // 3. The whole of Table 4: both columns, in the paper's order.
    out.push(table4_column(
        rows,
        1,
        "residual_rms_mps2",
        |m| m.residual_rms_mps2,
        " m/s²",
        3,
    ));
    out.push(table4_column(
        rows,
        2,
        "clutch_work_j",
        |m| Some(m.clutch_work_j),
        " J",
        0,
    ));
    out.extend(wear_claim(rows));
    out.extend(k_claim(scenario, sets, rows)?);
    out.extend(halves_claim(rows));
    Ok(out)
}

/// §5: every controller damps the shuffle (first p2p below `none`).
fn damps_claim(rows: &[(String, &Analysis)]) -> Vec<Claim> {
    let mut out = Vec::new();
    // 1. Every controller damps shuffle.
    let c1 = (
        "every paper controller damps the shuffle (first p2p below `none`)",
        "§5, Figs. 14, 15, 19, 22",
    );
    match find(rows, "none") {
        Some(none) if none.accel_p2p_first_mps2.is_some() => {
            let base = none.accel_p2p_first_mps2.unwrap_or(0.0);
            let mut each = Vec::new();
            let mut all = true;
            for (name, a) in rows
                .iter()
                .filter(|(n, _)| PAPER_CONTROLLERS.contains(&n.as_str()))
            {
                let p = a.metrics.accel_p2p_first_mps2.unwrap_or(f64::INFINITY);
                all &= p < base;
                let red = p2p_reduction_pct(&a.metrics, none).unwrap_or(f64::NAN);
                each.push(format!("{name} {p:.3} ({red:+.0} %)"));
            }
            out.push(Claim {
                claim: c1.0.into(),
                source: c1.1.into(),
                metric: "accel_p2p_first_mps2".into(),
                holds: Some(all),
                evidence: format!(
                    "none {base:.3} m/s²; {} (reduction against none)",
                    each.join(", ")
                ),
            });
        }
        _ => out.push(Claim {
            metric: "accel_p2p_first_mps2".into(),
            ..missing(c1.0, c1.1, "none")
        }),
    }
    out
}

/// §5: linear has the best acceleration response, one claim per metric (the verdicts differ).
fn best_response_claims(rows: &[(String, &Analysis)]) -> Vec<Claim> {
    let mut out = Vec::new();
    // 2. Linear has the best acceleration response of the three (§5), on
    // each of three metrics: the verdicts differ, so each is named.
    let three = [
        ("linear", find(rows, "linear")),
        ("rule-based", find(rows, "rule-based")),
        ("pulse", find(rows, "pulse")),
    ];
    let none = find(rows, "none");
    type Getter = fn(&Metrics) -> Option<f64>;
    let by: [(&str, &str, Getter, &str); 3] = [
        (
            "residual oscillation",
            "residual_rms_mps2",
            |m| m.residual_rms_mps2,
            " m/s²",
        ),
        (
            "first peak-to-peak",
            "accel_p2p_first_mps2",
            |m| m.accel_p2p_first_mps2,
            " m/s²",
        ),
        ("settling", "settling_time_s", |m| m.settling_time_s, " s"),
    ];
    for (label, metric, get, unit) in by {
        let claim = format!(
            "linear has the best acceleration response of rule-based / pulse / linear (by {label})"
        );
        let vals: Option<Vec<(&str, f64)>> = three
            .iter()
            .map(|(n, m)| m.and_then(get).map(|v| (*n, v)))
            .collect();
        match vals {
            Some(v) => {
                let best = v.iter().all(|(_, x)| v[0].1 <= *x);
                let baseline = none
                    .and_then(get)
                    .map_or(String::new(), |b| format!("; none {b:.3}{unit}"));
                out.push(Claim {
                    claim,
                    source: "§5, Table 4 'Performance'".into(),
                    metric: metric.into(),
                    holds: Some(best),
                    evidence: format!("{}{baseline}", measured_order(&v, unit, 3)),
                });
            }
            None => out.push(Claim {
                metric: metric.into(),
                ..missing(&claim, "§5", "rule-based, pulse and linear")
            }),
        }
    }
    out
}

/// §5: pulse has the least clutch wear of the three.
fn wear_claim(rows: &[(String, &Analysis)]) -> Vec<Claim> {
    let mut out = Vec::new();
    // 4. Pulse: least wear of the three (§5).
    let c3 = (
        "pulse has the least clutch wear of rule-based / pulse / linear",
        "§5",
    );
    match (
        find(rows, "rule-based"),
        find(rows, "pulse"),
        find(rows, "linear"),
    ) {
        (Some(r), Some(p), Some(l)) => out.push(Claim {
            claim: c3.0.into(),
            source: c3.1.into(),
            metric: "clutch_work_j".into(),
            holds: Some(p.clutch_work_j < r.clutch_work_j && p.clutch_work_j < l.clutch_work_j),
            evidence: format!(
                "clutch work: {}",
                measured_order(
                    &[
                        ("pulse", p.clutch_work_j),
                        ("rule-based", r.clutch_work_j),
                        ("linear", l.clutch_work_j)
                    ],
                    " J",
                    0
                )
            ),
        }),
        _ => out.push(Claim {
            metric: "clutch_work_j".into(),
            ..missing(c3.0, c3.1, "rule-based, pulse and linear")
        }),
    }
    out
}

/// §4.1, fig. 20: larger K, more overshoot and less slip (a K sweep in process).
fn k_claim(
    scenario: &str,
    sets: &[String],
    rows: &[(String, &Analysis)],
) -> anyhow::Result<Vec<Claim>> {
    let mut out = Vec::new();
    // 5. Larger K: more overshoot, less slip (the trend over a sweep).
    let c4 =
        "larger K gives more overshoot (the shunt) and less clutch slip (trend over K = 200…1200, in-process)";
    if find(rows, "linear").is_some() {
        let pts = k_sweep(scenario, sets)?;
        out.push(k_trend_claim(c4, &pts));
    } else {
        out.push(Claim {
            metric: "shunt_overshoot_pct, clutch_slip_rad".into(),
            ..missing(c4, "§4.1, Fig. 20", "linear")
        });
    }
    Ok(out)
}

/// §5: the gain schedule about halves the wear of K = 600.
fn halves_claim(rows: &[(String, &Analysis)]) -> Vec<Claim> {
    let mut out = Vec::new();
    // 6. The gain schedule about halves the wear of K = 600.
    let c5 = "the gain schedule (eq. 51) about halves the clutch wear of constant K = 600";
    match (find(rows, "gain-scheduled"), find(rows, "linear")) {
        (Some(g), Some(l)) => {
            let ratio = g.clutch_work_j / l.clutch_work_j.max(1e-9);
            out.push(Claim {
                claim: c5.into(),
                source: "§5 (Fig. 19c vs 22d)".into(),
                metric: "clutch_work_j".into(),
                holds: Some(ratio >= HALVES_RANGE.0 && ratio <= HALVES_RANGE.1),
                evidence: format!(
                    "clutch work {:.0} J vs {:.0} J: ratio {ratio:.2} (\"about half\": {:.2}–{:.2})",
                    g.clutch_work_j, l.clutch_work_j, HALVES_RANGE.0, HALVES_RANGE.1
                ),
            });
        }
        _ => out.push(Claim {
            metric: "clutch_work_j".into(),
            ..missing(c5, "§5", "gain-scheduled and linear")
        }),
    }
    out
}

/// Spearman's ρ of K against the fig. 20 quantities over a K sweep.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KTrend {
    /// ρ(K, `shunt_overshoot_pct`).
    pub shunt: f64,
    /// ρ(K, `clutch_slip_rad`).
    pub slip: f64,
    /// ρ(K, `accel_overshoot_pct`): the first peak, whichever phase it is in.
    pub first_peak: f64,
}

impl KTrend {
    pub fn of(pts: &[(f64, Metrics)]) -> Self {
        let ks: Vec<f64> = pts.iter().map(|p| p.0).collect();
        let rho = |get: fn(&Metrics) -> f64| {
            let v: Vec<f64> = pts.iter().map(|p| get(&p.1)).collect();
            spearman(&ks, &v)
        };
        KTrend {
            shunt: rho(|m| m.shunt_overshoot_pct.unwrap_or(0.0)),
            slip: rho(|m| m.clutch_slip_rad),
            first_peak: rho(|m| m.accel_overshoot_pct.unwrap_or(0.0)),
        }
    }
}

/// The fig. 20 trend on a K sweep: Spearman's ρ of K against the shunt
/// (`shunt_overshoot_pct`) and against the slip angle; the evidence also
/// gives ρ on the first-peak overshoot (`accel_overshoot_pct`), which a
/// late lock-up's bump can take for the shunt.
pub fn k_trend_claim(claim: &str, pts: &[(f64, Metrics)]) -> Claim {
    let first_peak: Vec<f64> = pts
        .iter()
        .map(|p| p.1.accel_overshoot_pct.unwrap_or(0.0))
        .collect();
    let r = KTrend::of(pts);
    let (r_shunt, r_slip) = (r.shunt, r.slip);
    Claim {
        claim: claim.into(),
        source: "§4.1, Fig. 20".into(),
        metric: "shunt_overshoot_pct, clutch_slip_rad (Spearman rho over K)".into(),
        holds: Some(r_shunt >= TREND_RHO && r_slip <= -TREND_RHO),
        evidence: format!(
            "rho(K, shunt) = {r_shunt:.2}, rho(K, slip) = {r_slip:.2} (need >= {TREND_RHO} / <= -{TREND_RHO}); on the first-peak overshoot (accel_overshoot_pct) rho = {:.2}; {}",
            r.first_peak,
            pts.iter()
                .zip(&first_peak)
                .map(|(p, fp)| format!(
                    "K={:.0}: shunt {:.1} % (first peak {fp:.1} %), slip {:.2} rad",
                    p.0,
                    p.1.shunt_overshoot_pct.unwrap_or(0.0),
                    p.1.clutch_slip_rad
                ))
                .collect::<Vec<_>>()
                .join("; ")
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spearman_sees_monotone_trends() {
        let x = [1.0, 2.0, 3.0, 4.0];
        assert_eq!(spearman(&x, &[1.0, 5.0, 7.0, 9.0]), 1.0);
        assert_eq!(spearman(&x, &[9.0, 7.0, 5.0, 1.0]), -1.0);
        assert!(spearman(&x, &[1.0, 9.0, 2.0, 8.0]).abs() < 0.5);
    }

    #[test]
    fn table4_order_compares_only_different_ratings() {
        // Wear column: pulse Very good < rule-based, gain-scheduled Moderate < linear Poor.
        let ok = [
            ("rule-based", "Moderate", 145.0),
            ("pulse", "Very good", 49.0),
            ("linear", "Poor", 291.0),
            ("gain-scheduled", "Moderate", 120.0),
        ];
        assert!(follows_ratings(&ok));
        let mut bad = ok;
        bad[1].2 = 6686.0;
        assert!(!follows_ratings(&bad));
        assert_eq!(
            measured_order(&[("a", 2.0), ("b", 1.0)], " J", 0),
            "b 1 J < a 2 J"
        );
    }
}
