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
/// the comparison's scenario and `--set`s): (K, overshoot %, slip angle rad, work J).
pub fn k_sweep(scenario: &str, sets: &[String]) -> anyhow::Result<Vec<(f64, f64, f64, f64)>> {
    K_SWEEP
        .iter()
        .map(|&k| {
            let mut s = sets.to_vec();
            s.push(format!("controller.gain={k}"));
            let spec = RunSpec::resolve(scenario, Some("linear"), &s)?;
            let m = crate::inprocess::run(&spec, 1)?.analyse(&spec).metrics;
            Ok((
                k,
                m.accel_overshoot_pct.unwrap_or(0.0),
                m.clutch_slip_rad,
                m.clutch_work_j,
            ))
        })
        .collect()
}

/// Evaluate every claim on the compared rows (and the K sweep).
pub fn evaluate(
    scenario: &str,
    sets: &[String],
    rows: &[(String, &Analysis)],
) -> anyhow::Result<Vec<Claim>> {
    let mut out = Vec::new();
    // 1. Every controller damps shuffle.
    let c1 = (
        "every paper controller damps the shuffle (first p2p below `none`)",
        "§5, Figs. 14, 15, 19, 22",
    );
    match find(rows, "none").and_then(|m| m.accel_p2p_first_mps2) {
        Some(base) => {
            let mut worst = Vec::new();
            let mut all = true;
            for (name, a) in rows
                .iter()
                .filter(|(n, _)| PAPER_CONTROLLERS.contains(&n.as_str()))
            {
                let p = a.metrics.accel_p2p_first_mps2.unwrap_or(f64::INFINITY);
                all &= p < base;
                worst.push(format!("{name} {p:.3}"));
            }
            out.push(Claim {
                claim: c1.0.into(),
                source: c1.1.into(),
                holds: Some(all),
                evidence: format!("none {base:.3} m/s²; {}", worst.join(", ")),
            });
        }
        None => out.push(missing(c1.0, c1.1, "none")),
    }
    let three = (
        find(rows, "rule-based"),
        find(rows, "pulse"),
        find(rows, "linear"),
    );
    // 2. Linear has the best acceleration response of the three.
    let c2 = ("linear has the best acceleration response of rule-based / pulse / linear (shortest settling)", "§5, Table 4 'Performance'");
    let c3 = (
        "pulse has the least clutch wear of rule-based / pulse / linear",
        "§5, Table 4 'Clutch wear'",
    );
    match three {
        (Some(r), Some(p), Some(l)) => {
            let st = |m: &Metrics| m.settling_time_s.unwrap_or(f64::INFINITY);
            out.push(Claim {
                claim: c2.0.into(),
                source: c2.1.into(),
                holds: Some(st(l) <= st(r) && st(l) <= st(p)),
                evidence: format!(
                    "settling: linear {:.2} s, rule-based {:.2} s, pulse {:.2} s; first p2p {:.3} / {:.3} / {:.3} m/s²",
                    st(l), st(r), st(p),
                    l.accel_p2p_first_mps2.unwrap_or(f64::NAN), r.accel_p2p_first_mps2.unwrap_or(f64::NAN), p.accel_p2p_first_mps2.unwrap_or(f64::NAN)
                ),
            });
            out.push(Claim {
                claim: c3.0.into(),
                source: c3.1.into(),
                holds: Some(p.clutch_work_j < r.clutch_work_j && p.clutch_work_j < l.clutch_work_j),
                evidence: format!(
                    "clutch work: pulse {:.0} J, rule-based {:.0} J, linear {:.0} J",
                    p.clutch_work_j, r.clutch_work_j, l.clutch_work_j
                ),
            });
        }
        _ => {
            out.push(missing(c2.0, c2.1, "rule-based, pulse and linear"));
            out.push(missing(c3.0, c3.1, "rule-based, pulse and linear"));
        }
    }
    // 4. Larger K: more overshoot, less slip (the trend over a sweep).
    let c4 =
        "larger K gives more overshoot and less clutch slip (trend over K = 200…1200, in-process)";
    if find(rows, "linear").is_some() {
        let pts = k_sweep(scenario, sets)?;
        let ks: Vec<f64> = pts.iter().map(|p| p.0).collect();
        let over: Vec<f64> = pts.iter().map(|p| p.1).collect();
        let slip: Vec<f64> = pts.iter().map(|p| p.2).collect();
        let (r_over, r_slip) = (spearman(&ks, &over), spearman(&ks, &slip));
        out.push(Claim {
            claim: c4.into(),
            source: "§4.1, Fig. 20".into(),
            holds: Some(r_over >= TREND_RHO && r_slip <= -TREND_RHO),
            evidence: format!(
                "Spearman rho(K, overshoot) = {r_over:.2}, rho(K, slip) = {r_slip:.2} (need >= {TREND_RHO} / <= -{TREND_RHO}); {}",
                pts.iter().map(|p| format!("K={:.0}: {:.1} %, {:.2} rad", p.0, p.1, p.2)).collect::<Vec<_>>().join("; ")
            ),
        });
    } else {
        out.push(missing(c4, "§4.1, Fig. 20", "linear"));
    }
    // 5. The gain schedule about halves the wear of K = 600.
    let c5 = "the gain schedule (eq. 51) about halves the clutch wear of constant K = 600";
    match (find(rows, "gain-scheduled"), find(rows, "linear")) {
        (Some(g), Some(l)) => {
            let ratio = g.clutch_work_j / l.clutch_work_j.max(1e-9);
            out.push(Claim {
                claim: c5.into(),
                source: "§5 (Fig. 19c vs 22d)".into(),
                holds: Some(ratio >= HALVES_RANGE.0 && ratio <= HALVES_RANGE.1),
                evidence: format!(
                    "clutch work {:.0} J vs {:.0} J: ratio {ratio:.2} (\"about half\": {:.2}–{:.2})",
                    g.clutch_work_j, l.clutch_work_j, HALVES_RANGE.0, HALVES_RANGE.1
                ),
            });
        }
        _ => out.push(missing(c5, "§5", "gain-scheduled and linear")),
    }
    Ok(out)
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
}
