//! Shrinking a failing candidate to the smallest perturbation that still
//! fails: fewest knobs perturbed, then each magnitude bisected towards its
//! nominal value (the shortest stuck window, the smallest delay, ...) down to
//! the knob's step. Deterministic: the same failing point shrinks to the same
//! case. Every run it takes is counted.

use serde::{Deserialize, Serialize};

use super::eval::{Evaluation, Target};
use super::explore::Point;
use super::space::quantise;
use super::space::{Domain, Knob, KnobValue};

/// The result of shrinking.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Shrunk {
    pub point: Point,
    pub eval: Evaluation,
    pub cost: f64,
    /// Runs shrinking took.
    pub runs: usize,
    /// Per bisected knob: the largest value towards nominal found to pass
    /// (the failure lies between it and the shrunk value).
    pub passing_neighbours: Vec<(String, KnobValue)>,
}

/// Shrinks `start` (which fails) as far as it still fails.
pub fn shrink(target: &Target, knobs: &[Knob], start: &Point, start_eval: &Evaluation) -> Shrunk {
    let mut runs = 0;
    let fails = |p: &Point, runs: &mut usize| -> Option<Evaluation> {
        *runs += 1;
        let e = target.evaluate(&p.sets(knobs));
        e.fails.then_some(e)
    };
    let mut point = start.clone();
    let mut eval = start_eval.clone();
    let mut neighbours = Vec::new();
    for round in 0..2 {
        // 1. Drop knobs, the costliest first.
        let mut order: Vec<usize> = point.values.iter().map(|(i, _)| *i).collect();
        order.sort_by(|a, b| {
            let c = |i: &usize| knobs[*i].cost(point.get(*i).expect("in the point"));
            c(b).total_cmp(&c(a)).then(a.cmp(b))
        });
        for i in order {
            let without = point.with(i, None);
            if let Some(e) = fails(&without, &mut runs) {
                (point, eval) = (without, e);
            }
        }
        // 2. Bisect each remaining float towards its nominal.
        neighbours.clear();
        let floats: Vec<usize> = point.values.iter().map(|(i, _)| *i).collect();
        for i in floats {
            let k = &knobs[i];
            let (
                Domain::Float { lo, hi, step },
                Some(KnobValue::Float(bad)),
                KnobValue::Float(good),
            ) = (&k.domain, point.get(i).cloned(), &k.nominal)
            else {
                // A seed or choice: try the nominal value once.
                if !k.is_nominal(point.get(i).expect("in the point")) {
                    let nominal = point.with(i, Some(k.nominal.clone()));
                    if let Some(e) = fails(&nominal, &mut runs) {
                        (point, eval) = (nominal.with(i, None), e);
                    }
                }
                continue;
            };
            let (mut pass, mut fail) = (*good, bad);
            while (fail - pass).abs() > *step * (1.0 + 1e-9) {
                let mid = quantise(0.5 * (pass + fail), *lo, *hi, *step);
                if mid == pass || mid == fail {
                    break;
                }
                let p = point.with(i, Some(KnobValue::Float(mid)));
                match fails(&p, &mut runs) {
                    Some(e) => {
                        fail = mid;
                        (point, eval) = (p, e);
                    }
                    None => pass = mid,
                }
            }
            neighbours.push((k.key.clone(), KnobValue::Float(pass)));
        }
        if round == 0 && point.values.len() <= 1 {
            break;
        }
    }
    let cost = point.cost(knobs);
    Shrunk {
        point,
        eval,
        cost,
        runs,
        passing_neighbours: neighbours,
    }
}
