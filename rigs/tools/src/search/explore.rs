//! The falsifying search: the candidates run ([`Run`]: the budget, `--time`,
//! the first falsification), and the `guided` strategy (the other
//! strategies: [`super::strategy`]).
//!
//! `guided` has two phases, both deterministic for a seed (every candidate's values come
//! from an RNG seeded by the search seed and the candidate's index, never
//! from the number of threads or from timing):
//! 1. **sampling** — the first half of the budget: each knob is perturbed
//!    with probability `min(1, 3 / knobs)` (sparse cases, as real faults
//!    are), its value uniform over its range;
//! 2. **guided** — batches of [`BATCH`]: the [`ELITES`] candidates with the
//!    smallest margin so far are mutated (Gaussian steps that shrink as the
//!    budget is spent, knobs switched on and off), so the search follows the
//!    robustness margin towards failure instead of sampling blindly.
//!
//! `--partition K/N`: sampling index i runs in slice `i mod N + 1` (the
//! slices are disjoint and together the unpartitioned sampling phase); each
//! slice then guides its own share of the rest from its own results.

use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

use super::eval::{Evaluation, Target};
use super::space::{quantise, Domain, Knob, KnobValue};

/// Candidates per guided generation (fixed: results must not depend on --jobs).
pub const BATCH: usize = 8;
/// Parents of a guided generation.
pub const ELITES: usize = 4;

/// One point of the space: a value per perturbed knob (absent = the
/// scenario's own value).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Point {
    /// (knob index, value), sorted by knob index.
    pub values: Vec<(usize, KnobValue)>,
}

impl Point {
    /// The `--set` overrides of this point.
    pub fn sets(&self, knobs: &[Knob]) -> Vec<String> {
        self.values
            .iter()
            .map(|(i, v)| knobs[*i].assignment(v))
            .collect()
    }

    /// How large a perturbation this is: the knobs' costs summed (each in
    /// [0, 1] of its range).
    pub fn cost(&self, knobs: &[Knob]) -> f64 {
        self.values.iter().map(|(i, v)| knobs[*i].cost(v)).sum()
    }

    /// Perturbed knobs that cost something (seeds alone do not count).
    pub fn perturbed(&self, knobs: &[Knob]) -> usize {
        self.values
            .iter()
            .filter(|(i, v)| knobs[*i].cost(v) > 0.0)
            .count()
    }

    pub fn get(&self, knob: usize) -> Option<&KnobValue> {
        self.values.iter().find(|(i, _)| *i == knob).map(|(_, v)| v)
    }

    /// This point with `knob` set to `v` (or removed: `None`).
    pub fn with(&self, knob: usize, v: Option<KnobValue>) -> Point {
        let mut values: Vec<(usize, KnobValue)> = self
            .values
            .iter()
            .filter(|(i, _)| *i != knob)
            .cloned()
            .collect();
        if let Some(v) = v {
            values.push((knob, v));
            values.sort_by_key(|(i, _)| *i);
        }
        Point { values }
    }

    /// `{key: value}` for reports and regression files.
    pub fn named(&self, knobs: &[Knob]) -> serde_json::Map<String, serde_json::Value> {
        self.values
            .iter()
            .map(|(i, v)| {
                (
                    knobs[*i].key.clone(),
                    serde_json::to_value(v).unwrap_or_default(),
                )
            })
            .collect()
    }
}

/// A candidate that ran.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Tried {
    /// Its index in the search (unique across partitions).
    pub index: usize,
    pub point: Point,
    pub eval: Evaluation,
    pub cost: f64,
}

/// How much to run.
#[derive(Debug, Clone, Copy)]
pub struct Budget {
    pub candidates: usize,
    /// Stop after the batch in which this much wall time has passed [s].
    pub time_s: Option<f64>,
    /// Stop after the batch with the first falsifying candidate (`rig
    /// search bench` counts the simulations to it).
    pub stop_at_first: bool,
}

/// The RNG of candidate `index` of a search with `seed`.
pub fn rng_of(seed: u64, index: usize) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(hil_core::link::draw_key(seed, index as u32) ^ index as u64)
}

fn uniform(knob: &Knob, rng: &mut ChaCha8Rng) -> KnobValue {
    match &knob.domain {
        Domain::Float { lo, hi, step } => {
            KnobValue::Float(quantise(lo + rng.gen::<f64>() * (hi - lo), *lo, *hi, *step))
        }
        Domain::Int { lo, hi } => KnobValue::Int(rng.gen_range(*lo..=*hi)),
        Domain::Choice { values } => {
            KnobValue::Text(values[rng.gen_range(0..values.len())].clone())
        }
    }
}

/// A sampling-phase point.
pub fn sample(knobs: &[Knob], seed: u64, index: usize) -> Point {
    let mut rng = rng_of(seed, index);
    let p_on = (3.0 / knobs.len() as f64).min(1.0);
    let mut values = Vec::new();
    for (i, k) in knobs.iter().enumerate() {
        // Draw both so a knob's value does not depend on the others' coins.
        let on = rng.gen::<f64>() < p_on;
        let v = uniform(k, &mut rng);
        if on {
            values.push((i, v));
        }
    }
    Point { values }
}

/// A guided point: `parent` mutated with steps of `sigma` (of each range).
pub fn mutate(knobs: &[Knob], parent: &Point, seed: u64, index: usize, sigma: f64) -> Point {
    let mut rng = rng_of(seed, index);
    let mut out = parent.clone();
    let toggle = (1.0 / knobs.len() as f64).max(0.05);
    for (i, k) in knobs.iter().enumerate() {
        let flip = rng.gen::<f64>() < toggle;
        let step: f64 = rng.sample(StandardNormal);
        let fresh = uniform(k, &mut rng);
        let current = out.get(i).cloned();
        let next = match (current, flip) {
            (None, true) => Some(fresh),
            (None, false) => None,
            (Some(_), true) => None,
            (Some(v), false) => Some(match (&k.domain, v) {
                (Domain::Float { lo, hi, step: q }, KnobValue::Float(x)) => {
                    KnobValue::Float(quantise(x + step * sigma * (hi - lo), *lo, *hi, *q))
                }
                // Seeds and choices: resample now and then.
                (_, v) => {
                    if step.abs() > 1.5 {
                        fresh
                    } else {
                        v
                    }
                }
            }),
        };
        out = out.with(i, next);
    }
    out
}

/// Evaluates `points` on `jobs` threads; results in the order of `points`.
pub fn evaluate_all(
    target: &Target,
    knobs: &[Knob],
    points: &[Point],
    jobs: usize,
) -> Vec<Evaluation> {
    let next = AtomicUsize::new(0);
    let mut out: Vec<Option<Evaluation>> = vec![None; points.len()];
    std::thread::scope(|s| {
        let handles: Vec<_> = (0..jobs.max(1).min(points.len().max(1)))
            .map(|_| {
                s.spawn(|| {
                    let mut mine = Vec::new();
                    loop {
                        let i = next.fetch_add(1, Ordering::Relaxed);
                        if i >= points.len() {
                            break;
                        }
                        mine.push((i, target.evaluate(&points[i].sets(knobs))));
                    }
                    mine
                })
            })
            .collect();
        for h in handles {
            for (i, e) in h.join().expect("an evaluation thread panicked") {
                out[i] = Some(e);
            }
        }
    });
    out.into_iter()
        .map(|e| e.expect("every point evaluated"))
        .collect()
}

/// Orders candidates by how close they came to failing (smallest margin
/// first; errors last; ties by index).
pub fn by_margin(a: &Tried, b: &Tried) -> std::cmp::Ordering {
    let key = |t: &Tried| {
        if t.eval.margin.is_nan() {
            f64::INFINITY
        } else {
            t.eval.margin
        }
    };
    key(a).total_cmp(&key(b)).then(a.index.cmp(&b.index))
}

/// The search's progress line: how many candidates falsify the scenario so
/// far, and the closest margin seen (< 0: a failure).
pub fn progress_line(tried: &[Tried]) -> String {
    let failing = tried.iter().filter(|t| t.eval.fails).count();
    let closest = tried
        .iter()
        .map(|t| t.eval.margin)
        .filter(|m| m.is_finite())
        .fold(f64::INFINITY, f64::min);
    if closest.is_finite() {
        format!("{failing} failing so far, closest margin {closest:+.3}")
    } else {
        format!("{failing} failing so far")
    }
}

/// The candidates run so far, and when to stop: the budget, `--time`, or
/// (for `rig search bench`) the first falsification.
pub struct Run<'a> {
    pub target: &'a Target,
    pub knobs: &'a [Knob],
    pub budget: Budget,
    pub jobs: usize,
    pub tried: Vec<Tried>,
    pub timed_out: bool,
    started: Instant,
    on_batch: &'a dyn Fn(&[Tried]),
}

impl<'a> Run<'a> {
    pub fn new(
        target: &'a Target,
        knobs: &'a [Knob],
        budget: Budget,
        jobs: usize,
        on_batch: &'a dyn Fn(&[Tried]),
    ) -> Run<'a> {
        Run {
            target,
            knobs,
            budget,
            jobs,
            tried: Vec::new(),
            timed_out: false,
            started: Instant::now(),
            on_batch,
        }
    }

    /// Evaluates `points` (candidate indices `idx`) on the run's threads.
    pub fn record(&mut self, idx: Vec<usize>, points: Vec<Point>) -> Vec<f64> {
        let evals = evaluate_all(self.target, self.knobs, &points, self.jobs);
        let margins = evals.iter().map(|e| e.margin).collect();
        for ((index, point), eval) in idx.into_iter().zip(points).zip(evals) {
            let cost = point.cost(self.knobs);
            self.tried.push(Tried {
                index,
                point,
                eval,
                cost,
            });
        }
        (self.on_batch)(&self.tried);
        margins
    }

    /// No more candidates: out of time (remembered), or falsified with
    /// `stop_at_first`.
    pub fn should_stop(&mut self) -> bool {
        if self
            .budget
            .time_s
            .is_some_and(|t| self.started.elapsed().as_secs_f64() >= t)
        {
            self.timed_out = true;
        }
        self.timed_out || (self.budget.stop_at_first && self.tried.iter().any(|t| t.eval.fails))
    }

    /// Candidates per evaluation round when the points do not depend on
    /// each other's results (enough to keep every thread busy).
    pub fn chunk(&self) -> usize {
        BATCH * self.jobs.max(1)
    }
}

/// The best failing candidate to shrink: the one that failed by the most
/// (smallest margin), ties by index.
pub fn worst_failure(tried: &[Tried]) -> Option<&Tried> {
    tried
        .iter()
        .filter(|t| t.eval.fails)
        .min_by(|a, b| by_margin(a, b))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn knobs() -> Vec<Knob> {
        let s = super::super::space::parse("s.toml", None, &|_| None).unwrap();
        s.knobs
    }

    #[test]
    fn points_depend_only_on_seed_and_index() {
        let k = knobs();
        assert_eq!(sample(&k, 1, 7), sample(&k, 1, 7));
        assert_ne!(sample(&k, 1, 7), sample(&k, 2, 7));
        let p = sample(&k, 1, 7);
        assert_eq!(mutate(&k, &p, 1, 9, 0.1), mutate(&k, &p, 1, 9, 0.1));
        // Values stay on their knob's grid and inside its range.
        for i in 0..200 {
            for (ki, v) in sample(&k, 3, i).values {
                if let (Domain::Float { lo, hi, step }, KnobValue::Float(x)) = (&k[ki].domain, v) {
                    assert!((*lo..=*hi).contains(&x));
                    let n = (x - lo) / step;
                    assert!((n - n.round()).abs() < 1e-9);
                }
            }
        }
    }

    #[test]
    fn sampling_perturbs_a_few_knobs_at_a_time() {
        let k = knobs();
        let mean = (0..400)
            .map(|i| sample(&k, 5, i).values.len())
            .sum::<usize>() as f64
            / 400.0;
        assert!((2.0..4.0).contains(&mean), "{mean}");
    }

    #[test]
    fn a_point_with_a_knob_removed_and_set_again_is_sorted() {
        let p = Point::default()
            .with(3, Some(KnobValue::Float(1.0)))
            .with(1, Some(KnobValue::Int(2)));
        assert_eq!(p.values.iter().map(|(i, _)| *i).collect::<Vec<_>>(), [1, 3]);
        assert_eq!(p.with(3, None).values.len(), 1);
    }
}
