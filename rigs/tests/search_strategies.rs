//! `rig search --strategy` (issue 33), in process: random and CMA-ES are
//! deterministic for their seed whatever the thread count, stop at the
//! first falsification when asked (counting simulations in index order),
//! partition into disjoint slices, and CMA-ES climbs the margin to a
//! failure that needs two knobs at once. (Which strategy is *better* is a
//! benchmark, `rig search bench rigs/falsification`: PERFORMANCE.md.)

use std::path::Path;

use rig_tools::search::bench::summarise;
use rig_tools::search::explore::{Budget, Tried};
use rig_tools::search::load;
use rig_tools::search::strategy::{self, Strategy};
use rig_tools::suite::partition::Partition;

/// A 4 s tip-in at 1 s with the gain-scheduled ECU; the first
/// peak-to-peak's bound; the command and sensor links' delays as knobs.
fn scenario(dir: &Path, bound: &str) -> String {
    let text = format!(
        r#"
name = "two-delays"
[drive]
gear = 2
duration_s = 4.0
engine_torque = [[1.0, 10.0], [1.1, 90.0]]
[controller]
name = "gain-scheduled"
[expect]
accel_p2p_first_mps2 = "{bound}"
[search]
"links.controller_actuator.delay_ms" = "0..20 step 1"
"links.sensors_controller.delay_ms" = "0..20 step 1"
"#
    );
    let path = dir.join("two-delays.toml");
    std::fs::write(&path, text).unwrap();
    path.display().to_string()
}

fn run(
    file: &str,
    strategy: Strategy,
    seed: u64,
    budget: Budget,
    partition: Partition,
    jobs: usize,
) -> Vec<Tried> {
    let (target, space) = load(file, None, &[]).unwrap();
    strategy::search(
        strategy,
        &target,
        &space.knobs,
        seed,
        budget,
        partition,
        jobs,
        &|_| {},
    )
    .0
}

fn knobs(file: &str) -> Vec<rig_tools::search::space::Knob> {
    load(file, None, &[]).unwrap().1.knobs
}

fn budget(n: usize, stop_at_first: bool) -> Budget {
    Budget {
        candidates: n,
        time_s: None,
        stop_at_first,
    }
}

const WHOLE: Partition = Partition { k: 1, n: 1 };

#[test]
fn random_and_cmaes_are_deterministic_for_their_seed_whatever_the_threads() {
    let dir = tempfile::tempdir().unwrap();
    let file = scenario(dir.path(), "< 10");
    for strategy in [Strategy::Random, Strategy::Cmaes] {
        let one = run(&file, strategy, 3, budget(32, false), WHOLE, 1);
        let two = run(&file, strategy, 3, budget(32, false), WHOLE, 2);
        assert_eq!(one.len(), 32, "{strategy}");
        assert_eq!(one, two, "{strategy}: same seed, 1 vs 2 threads");
        let other = run(&file, strategy, 4, budget(32, false), WHOLE, 2);
        assert_ne!(
            one.iter().map(|t| &t.point).collect::<Vec<_>>(),
            other.iter().map(|t| &t.point).collect::<Vec<_>>(),
            "{strategy}: another seed, other candidates"
        );
        // Both set every knob (the space's uniform measure), unlike the
        // guided strategy's sparse sampling.
        assert!(one.iter().all(|t| t.point.values.len() == 2), "{strategy}");
    }
}

#[test]
fn a_bench_search_stops_after_the_generation_of_its_first_falsification() {
    let dir = tempfile::tempdir().unwrap();
    // Nominally 0.3 m/s²-ish; "< 0.01" fails everywhere: the first
    // candidate falsifies.
    let file = scenario(dir.path(), "< 0.01");
    for strategy in Strategy::ALL {
        let tried = run(&file, strategy, 1, budget(200, true), WHOLE, 2);
        let r = summarise("T", strategy, 1, &knobs(&file), &tried, 0.0);
        assert_eq!(r.simulations_to_first, Some(1), "{strategy}");
        assert!(
            tried.len() < 200,
            "{strategy}: stopped early, ran {}",
            tried.len()
        );
    }
    // A bound nothing breaks: the whole budget, no falsification.
    let file = scenario(dir.path(), "< 100");
    let tried = run(&file, Strategy::Cmaes, 1, budget(24, true), WHOLE, 2);
    let r = summarise("T", Strategy::Cmaes, 1, &knobs(&file), &tried, 0.0);
    assert_eq!((r.falsified, r.simulations), (false, 24));
}

#[test]
fn random_partitions_are_disjoint_and_together_the_whole_search() {
    let dir = tempfile::tempdir().unwrap();
    let file = scenario(dir.path(), "< 10");
    let whole = run(&file, Strategy::Random, 5, budget(18, false), WHOLE, 2);
    let mut parts: Vec<Tried> = (1..=3)
        .flat_map(|k| {
            run(
                &file,
                Strategy::Random,
                5,
                budget(18, false),
                Partition { k, n: 3 },
                2,
            )
        })
        .collect();
    parts.sort_by_key(|t| t.index);
    assert_eq!(parts, whole);
    // CMA-ES slices run their own searches on disjoint indices.
    let mut idx: Vec<usize> = (1..=2)
        .flat_map(|k| {
            run(
                &file,
                Strategy::Cmaes,
                5,
                budget(32, false),
                Partition { k, n: 2 },
                2,
            )
        })
        .map(|t| t.index)
        .collect();
    let n = idx.len();
    idx.sort();
    idx.dedup();
    assert_eq!((idx.len(), n), (32, 32));
}

/// The failure needs both links delayed: the bound is set just below the
/// worst first peak-to-peak of a coarse grid, so only a small corner of
/// the space fails. CMA-ES must get there by following the margin.
#[test]
fn cmaes_climbs_the_margin_to_a_failure_of_two_knobs_at_once() {
    let dir = tempfile::tempdir().unwrap();
    let probe = scenario(dir.path(), "< 1000");
    let (target, _) = load(&probe, None, &[]).unwrap();
    let p2p = |a: f64, s: f64| {
        target
            .metrics(&[
                format!("links.controller_actuator.delay_ms={a:?}"),
                format!("links.sensors_controller.delay_ms={s:?}"),
            ])
            .unwrap()["accel_p2p_first_mps2"]
            .as_f64()
            .unwrap()
    };
    let grid: Vec<(f64, f64, f64)> = (0..=4)
        .flat_map(|i| (0..=4).map(move |j| (i as f64 * 5.0, j as f64 * 5.0)))
        .map(|(a, s)| (a, s, p2p(a, s)))
        .collect();
    let worst = grid
        .iter()
        .cloned()
        .fold((0.0, 0.0, f64::MIN), |w, g| if g.2 > w.2 { g } else { w });
    let nominal = p2p(0.0, 0.0);
    // Fails only above 95 % of the way from nominal to the grid's worst.
    let bound = nominal + 0.95 * (worst.2 - nominal);
    println!(
        "nominal {nominal:.4}, grid worst {:.4} at ({}, {}) ms, bound {bound:.4}",
        worst.2, worst.0, worst.1
    );
    let file = scenario(dir.path(), &format!("< {bound:?}"));
    let tried = run(&file, Strategy::Cmaes, 2, budget(160, true), WHOLE, 2);
    let r = summarise("T", Strategy::Cmaes, 2, &knobs(&file), &tried, 0.0);
    assert!(
        r.falsified,
        "closest margin {:+.4} in {} simulations",
        r.closest_margin, r.simulations
    );
}
