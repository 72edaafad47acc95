//! How `rig search` picks candidates: `--strategy guided|random|cmaes`.
//!
//! - **cmaes** (the default): CMA-ES ([`super::cmaes`]) on the normalised
//!   robustness margin, in the knobs' unit cube. An initial design of
//!   [`INITIAL`] uniform candidates (the random strategy's first ones),
//!   CMA-ES from the closest of them, restarts from fresh uniform points
//!   when it stalls (steps below [`MIN_STEP`] of a range, or
//!   [`STALE_GENERATIONS`] without a smaller margin). It is the default
//!   because it measured best: PERFORMANCE.md, "The falsification
//!   benchmark".
//! - **guided** (the first strategy, [`super::explore`]): sparse sampling
//!   for half the budget (a few knobs at a time, as real faults are), then
//!   mutation of the candidates closest to failing.
//! - **random**: the falsification literature's baseline. Every knob
//!   uniform over its range ([`super::space::Knob::from_unit`]), every
//!   candidate independent.
//!
//! All three are deterministic for a seed: candidate `i`'s random numbers
//! come from the seed and `i` alone, and the generations are fixed in size
//! ([`BATCH`]), so `--jobs` changes nothing but the wall time.

use rand::Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

use super::cmaes::Cmaes;
use super::eval::Target;
use super::explore::{by_margin, mutate, rng_of, sample, Budget, Point, Run, Tried, BATCH, ELITES};
use super::space::Knob;
use crate::suite::partition::Partition;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Strategy {
    Guided,
    Random,
    #[default]
    Cmaes,
}

impl Strategy {
    /// What a search.json without the field (written before there were
    /// strategies) used.
    pub fn before_strategies() -> Strategy {
        Strategy::Guided
    }

    pub const ALL: [Strategy; 3] = [Strategy::Guided, Strategy::Random, Strategy::Cmaes];

    pub fn name(self) -> &'static str {
        match self {
            Strategy::Guided => "guided",
            Strategy::Random => "random",
            Strategy::Cmaes => "cmaes",
        }
    }
}

impl std::str::FromStr for Strategy {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Strategy::ALL
            .into_iter()
            .find(|x| x.name() == s)
            .ok_or_else(|| format!("expected guided, random or cmaes, got \"{s}\""))
    }
}

impl std::fmt::Display for Strategy {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Runs the search with `strategy`. `on_batch` is shown every candidate
/// run so far.
#[allow(clippy::too_many_arguments)]
pub fn search(
    strategy: Strategy,
    target: &Target,
    knobs: &[Knob],
    seed: u64,
    budget: Budget,
    partition: Partition,
    jobs: usize,
    on_batch: &dyn Fn(&[Tried]),
) -> (Vec<Tried>, bool) {
    let mut run = Run::new(target, knobs, budget, jobs, on_batch);
    match strategy {
        Strategy::Guided => guided(&mut run, seed, partition),
        Strategy::Random => random(&mut run, seed, partition),
        Strategy::Cmaes => cmaes(&mut run, seed, partition),
    }
    (run.tried, run.timed_out)
}

/// `--strategy guided`: sparse sampling for half the budget, then
/// mutation of the closest candidates.
fn guided(run: &mut Run, seed: u64, partition: Partition) {
    let knobs = run.knobs;
    let budget = run.budget;
    let sampling = budget.candidates.div_ceil(2).max(1);
    let guided_total = budget.candidates - sampling.min(budget.candidates);
    // Phase 1, in chunks so --time can stop it.
    let mine: Vec<usize> = (0..sampling).filter(|i| partition.contains(*i)).collect();
    for chunk in mine.chunks(run.chunk()) {
        if run.should_stop() {
            return;
        }
        let points = chunk.iter().map(|i| sample(knobs, seed, *i)).collect();
        run.record(chunk.to_vec(), points);
    }
    // Phase 2: this slice's share of the guided budget, with indices unique
    // across slices.
    let share = guided_total.div_ceil(partition.n);
    let mut done = 0;
    while done < share {
        if run.should_stop() {
            return;
        }
        let mut ranked: Vec<&Tried> = run
            .tried
            .iter()
            .filter(|t| t.eval.error.is_none())
            .collect();
        ranked.sort_by(|a, b| by_margin(a, b));
        let elites: Vec<Point> = ranked
            .iter()
            .take(ELITES)
            .map(|t| t.point.clone())
            .collect();
        let n = BATCH.min(share - done);
        let progress = done as f64 / share.max(1) as f64;
        let sigma = 0.15 * (1.0 - progress) + 0.02;
        let idx: Vec<usize> = (0..n)
            .map(|j| sampling + (partition.k - 1) + partition.n * (done + j))
            .collect();
        let points: Vec<Point> = idx
            .iter()
            .enumerate()
            .map(|(j, &i)| match elites.get(j % elites.len().max(1)) {
                Some(parent) => mutate(knobs, parent, seed, i, sigma),
                None => sample(knobs, seed, i),
            })
            .collect();
        run.record(idx, points);
        done += n;
    }
}

/// Uniform candidates of the CMA-ES initial design.
pub const INITIAL: usize = 2 * BATCH;
/// CMA-ES's first step, as a share of every range.
pub const SIGMA0: f64 = 0.3;
/// A CMA-ES run whose steps are below this share of a range has converged.
pub const MIN_STEP: f64 = 0.005;
/// Generations without a smaller margin before a restart.
pub const STALE_GENERATIONS: usize = 12;

/// Candidate `index`'s point in the unit cube, uniform.
pub fn unit_uniform(n: usize, seed: u64, index: usize) -> Vec<f64> {
    let mut rng = rng_of(seed, index);
    (0..n).map(|_| rng.gen::<f64>()).collect()
}

/// The point of the unit vector `u`: every knob set.
pub fn point_of(knobs: &[Knob], u: &[f64]) -> Point {
    Point {
        values: knobs
            .iter()
            .zip(u)
            .enumerate()
            .map(|(i, (k, x))| (i, k.from_unit(*x)))
            .collect(),
    }
}

/// A uniform candidate of the whole space.
pub fn uniform_point(knobs: &[Knob], seed: u64, index: usize) -> Point {
    point_of(knobs, &unit_uniform(knobs.len(), seed, index))
}

/// `--strategy random`: candidate `i` of the budget in slice `i mod N + 1`.
pub fn random(run: &mut Run, seed: u64, partition: Partition) {
    let mine: Vec<usize> = (0..run.budget.candidates)
        .filter(|i| partition.contains(*i))
        .collect();
    for chunk in mine.chunks(run.chunk()) {
        if run.should_stop() {
            return;
        }
        let points = chunk
            .iter()
            .map(|i| uniform_point(run.knobs, seed, *i))
            .collect();
        run.record(chunk.to_vec(), points);
    }
}

/// `--strategy cmaes`. Each slice of a partition runs its own CMA-ES on
/// its share of the budget (indices `k - 1 + N j`, unique across slices).
pub fn cmaes(run: &mut Run, seed: u64, partition: Partition) {
    let n = run.knobs.len();
    let share = run.budget.candidates.div_ceil(partition.n);
    let index = |j: usize| (partition.k - 1) + partition.n * j;
    let mut j = 0;
    // The initial design.
    let first = INITIAL.min(share);
    let us: Vec<Vec<f64>> = (0..first)
        .map(|j| unit_uniform(n, seed, index(j)))
        .collect();
    if run.should_stop() {
        return;
    }
    let margins = run.record(
        (0..first).map(index).collect(),
        us.iter().map(|u| point_of(run.knobs, u)).collect(),
    );
    j += first;
    let closest = (0..first)
        .min_by(|&a, &b| key(margins[a]).total_cmp(&key(margins[b])))
        .unwrap_or(0);
    let mut start = us.get(closest).cloned().unwrap_or_else(|| vec![0.5; n]);
    let mut restart = 0usize;
    'restarts: while j < share {
        let mut es = Cmaes::new(start, SIGMA0, BATCH);
        let mut best = f64::INFINITY;
        let mut stale = 0;
        loop {
            if j >= share || run.should_stop() {
                break 'restarts;
            }
            let m = BATCH.min(share - j);
            let ids: Vec<usize> = (j..j + m).map(index).collect();
            let us: Vec<Vec<f64>> = ids
                .iter()
                .map(|&i| es.sample(&normals(n, seed, i)))
                .collect();
            let points = us.iter().map(|u| point_of(run.knobs, u)).collect();
            let margins = run.record(ids, points);
            j += m;
            if m < BATCH {
                break 'restarts; // the budget's last, partial generation
            }
            es.tell(&us, &margins);
            let generation_best = margins
                .iter()
                .cloned()
                .map(key)
                .fold(f64::INFINITY, f64::min);
            if generation_best < best - 1e-9 {
                best = generation_best;
                stale = 0;
            } else {
                stale += 1;
            }
            if es.stalled(MIN_STEP) || stale >= STALE_GENERATIONS {
                break;
            }
        }
        restart += 1;
        // A fresh start, drawn from a seed no candidate uses.
        start = unit_uniform(n, seed ^ 0x005E_ED0F_CA5E, restart);
    }
}

/// A margin as CMA-ES ranks it: an error is the worst.
fn key(m: f64) -> f64 {
    if m.is_nan() {
        f64::INFINITY
    } else {
        m
    }
}

/// Candidate `index`'s standard normal vector.
fn normals(n: usize, seed: u64, index: usize) -> Vec<f64> {
    let mut rng = rng_of(seed, index);
    (0..n).map(|_| rng.sample(StandardNormal)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn knobs() -> Vec<Knob> {
        super::super::space::parse("s.toml", None, &|_| None)
            .unwrap()
            .knobs
    }

    #[test]
    fn names_round_trip() {
        for s in Strategy::ALL {
            assert_eq!(s.name().parse::<Strategy>(), Ok(s));
        }
        assert!("annealing".parse::<Strategy>().is_err());
    }

    #[test]
    fn uniform_points_set_every_knob_and_cover_the_ranges() {
        let k = knobs();
        let points: Vec<Point> = (0..400).map(|i| uniform_point(&k, 3, i)).collect();
        assert!(points.iter().all(|p| p.values.len() == k.len()));
        assert_eq!(uniform_point(&k, 3, 9), uniform_point(&k, 3, 9));
        // The mean cost of a uniform float knob is about half its range
        // (nominal at an end), far above the sparse sampling's.
        let mean_cost = points.iter().map(|p| p.cost(&k)).sum::<f64>() / 400.0;
        assert!(mean_cost > 2.0, "{mean_cost}");
    }
}
