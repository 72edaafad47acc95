//! `rig search` as a library (issue 21), in process: a planted failure is
//! found and shrunk to its known boundary; a search is deterministic for its
//! seed whatever the thread count; partitions are disjoint and together the
//! unpartitioned search's sampling phase. (The CLI, the regression case
//! under `rig test`, lockstep confirmation and replay are in
//! tests/tests/search.rs: they need the real processes.)

use std::path::Path;

use rig_tools::search::explore::{self, Budget, Tried};
use rig_tools::search::space::{Domain, KnobValue};
use rig_tools::search::strategy;
use rig_tools::search::{load, shrink};
use rig_tools::suite::partition::Partition;

/// The ECU's command link delay, searched over 0–20 ms in 0.5 ms steps.
const DELAY: &str = "links.controller_actuator.delay_ms";
const STEP_MS: f64 = 0.5;

/// A 7.5 s tip-in (1.5 s after the event: the first shuffle swing) with the
/// linear controller, an expectation on its first peak-to-peak, and a
/// search space of the command delay and the sensor link's noise.
fn scenario(dir: &Path, bound: &str) -> String {
    let text = format!(
        r#"
name = "planted"
[drive]
gear = 2
duration_s = 7.5
engine_torque = [[6.0, 10.0], [6.1, 90.0]]
[controller]
name = "linear"
[expect]
accel_p2p_first_mps2 = "{bound}"
[search]
seed = 7
"{DELAY}" = "0..20 step {STEP_MS}"
"links.sensors_controller.noise_std" = "0..0.002 step 0.0001"
"#
    );
    let path = dir.join("planted.toml");
    std::fs::write(&path, text).unwrap();
    path.display().to_string()
}

fn p2p_at(file: &str, delay_ms: f64) -> f64 {
    let (target, _) = load(file, None, &[]).unwrap();
    target.metrics(&[format!("{DELAY}={delay_ms:?}")]).unwrap()["accel_p2p_first_mps2"]
        .as_f64()
        .unwrap()
}

/// The planted boundary: the bound is the first peak-to-peak at 6 ms of
/// command delay, so (a) every delay up to 6 ms passes "<= it" — checked by
/// brute force over the grid — and the first failing grid delay above it is
/// the known boundary the search must find and shrink to, within one step.
#[test]
fn a_planted_delay_failure_is_found_and_shrunk_to_its_boundary() {
    let dir = tempfile::tempdir().unwrap();
    let probe = scenario(dir.path(), "<= 1000");
    let grid: Vec<f64> = (0..=40).map(|i| i as f64 * STEP_MS).collect();
    let p2p: Vec<f64> = grid.iter().map(|d| p2p_at(&probe, *d)).collect();
    let limit = p2p[..=12].iter().cloned().fold(f64::MIN, f64::max);
    let first_fail = grid
        .iter()
        .zip(&p2p)
        .find(|(_, p)| **p > limit)
        .map(|(d, _)| *d)
        .expect("some delay in 0-20 ms worsens the first peak-to-peak");
    println!(
        "p2p by delay: {p2p:?}\nplanted bound <= {limit}: first failing delay {first_fail} ms"
    );

    let file = scenario(dir.path(), &format!("<= {limit:?}"));
    let (target, space) = load(&file, None, &[]).unwrap();
    assert!(!target.evaluate(&[]).fails, "the nominal case passes");
    let (tried, _) = strategy::search(
        strategy::Strategy::Guided,
        &target,
        &space.knobs,
        space.seed,
        Budget {
            candidates: 48,
            time_s: None,
            stop_at_first: false,
        },
        Partition { k: 1, n: 1 },
        2,
        &|_| {},
    );
    assert_eq!(tried.len(), 48);
    let worst = explore::worst_failure(&tried).expect("the search finds the planted failure");
    let s = shrink::shrink(&target, &space.knobs, &worst.point, &worst.eval);
    let delay = space.knobs.iter().position(|k| k.key == DELAY).unwrap();
    // Fewest knobs: the noise is not needed to fail, so it is dropped.
    assert_eq!(s.point.values.len(), 1, "{:?}", s.point);
    let Some(KnobValue::Float(found)) = s.point.get(delay) else {
        panic!("the shrunk case perturbs the delay: {:?}", s.point)
    };
    assert!(s.eval.fails);
    // Smallest magnitude: a failing delay whose next step down passes.
    let pass_below = target.evaluate(&[format!("{DELAY}={:?}", found - STEP_MS)]);
    assert!(!pass_below.fails, "{} ms still fails", found - STEP_MS);
    assert!(
        (found - first_fail).abs() <= STEP_MS + 1e-9,
        "shrunk to {found} ms, the planted boundary is {first_fail} ms"
    );
}

fn knob_count(file: &str) -> usize {
    load(file, None, &[]).unwrap().1.knobs.len()
}

fn run(file: &str, seed: u64, budget: usize, partition: Partition, jobs: usize) -> Vec<Tried> {
    let (target, space) = load(file, None, &[]).unwrap();
    strategy::search(
        strategy::Strategy::Guided,
        &target,
        &space.knobs,
        seed,
        Budget {
            candidates: budget,
            time_s: None,
            stop_at_first: false,
        },
        partition,
        jobs,
        &|_| {},
    )
    .0
}

#[test]
fn a_search_is_deterministic_for_its_seed_whatever_the_threads() {
    let dir = tempfile::tempdir().unwrap();
    let file = scenario(dir.path(), "<= 0.3");
    assert_eq!(knob_count(&file), 2);
    let one = run(&file, 3, 24, Partition { k: 1, n: 1 }, 1);
    let two = run(&file, 3, 24, Partition { k: 1, n: 1 }, 2);
    assert_eq!(one, two, "same seed, 1 vs 2 threads");
    let other = run(&file, 4, 24, Partition { k: 1, n: 1 }, 2);
    assert_ne!(
        one.iter().map(|t| &t.point).collect::<Vec<_>>(),
        other.iter().map(|t| &t.point).collect::<Vec<_>>(),
        "another seed, other candidates"
    );
}

#[test]
fn partitions_are_disjoint_and_cover_the_sampling_phase() {
    let dir = tempfile::tempdir().unwrap();
    let file = scenario(dir.path(), "<= 0.3");
    let budget = 24;
    let sampling = budget / 2;
    let whole = run(&file, 5, budget, Partition { k: 1, n: 1 }, 2);
    let parts: Vec<Vec<Tried>> = (1..=3)
        .map(|k| run(&file, 5, budget, Partition { k, n: 3 }, 2))
        .collect();
    let mut indices: Vec<usize> = parts.iter().flatten().map(|t| t.index).collect();
    let n = indices.len();
    indices.sort();
    indices.dedup();
    assert_eq!(indices.len(), n, "no candidate index in two partitions");
    // The sampling phase: the same candidates, evaluated the same, split.
    let mut sampled: Vec<&Tried> = parts
        .iter()
        .flatten()
        .filter(|t| t.index < sampling)
        .collect();
    sampled.sort_by_key(|t| t.index);
    let whole_sampled: Vec<&Tried> = whole.iter().filter(|t| t.index < sampling).collect();
    assert_eq!(sampled, whole_sampled);
    // Each slice's share of the guided phase, together the budget.
    assert_eq!(n, budget);
}

#[test]
fn a_knob_the_rig_rejects_is_bad_input_before_anything_runs() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bad.toml");
    std::fs::write(
        &path,
        "[drive]\ngear = 2\nduration_s = 7.0\nengine_torque = [[6.0, 10.0], [6.1, 90.0]]\n[expect]\nfaults = []\n[search]\n\"links.controller_actuator.delay_ms\" = \"0..90000\"\n",
    )
    .unwrap();
    let e = load(&path.display().to_string(), None, &[]).unwrap_err();
    let msg = e.to_string();
    assert!(
        msg.contains("bad.toml") && msg.contains("search.links.controller_actuator.delay_ms"),
        "{msg}"
    );
    let space = load(&scenario(dir.path(), "< 1"), None, &[]).unwrap().1;
    assert!(space
        .knobs
        .iter()
        .all(|k| matches!(k.domain, Domain::Float { .. })));
}

/// `[[expect.signal]]` assessments take part: the candidate's margin is the
/// assessment's own normalised robustness (margin / its bound's scale), and
/// a failure of the assessment alone is found and shrunk.
#[test]
fn signal_assessments_are_searched_with_their_own_margins() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("damped.toml");
    std::fs::write(
        &path,
        format!(
            r#"
[drive]
gear = 2
duration_s = 10.0
engine_torque = [[6.0, 10.0], [6.1, 90.0]]
[controller]
name = "gain-scheduled"
[expect]
faults = []
[[expect.signal]]
name = "damped"
always = "|vehicle_accel - final| < 0.1 m/s²"
from = "event + 1.2 s"
to = "end"
[search]
seed = 2
"{DELAY}" = "0..40 step 1"
"#
        ),
    )
    .unwrap();
    let file = path.display().to_string();
    let (target, space) = load(&file, None, &[]).unwrap();
    let nominal = target.evaluate(&[]);
    let spec = target.spec(&[]).unwrap();
    let (trace, _) = rig_run::pipeline::run_inprocess(&spec).unwrap();
    let rec = rig_run::assess::Recorded::from_run(&trace, spec.drive.duration_s);
    let outcome = &rig_run::assess::evaluate(&rec, &target.expect.signals)[0];
    let own = outcome.robustness().unwrap().normalised();
    assert!(own > 0.0 && !nominal.fails, "{outcome:?}");
    assert_eq!(nominal.margin, own);
    assert!(
        nominal.decided_by.starts_with("damped: always"),
        "{nominal:?}"
    );

    let (tried, _) = strategy::search(
        strategy::Strategy::Guided,
        &target,
        &space.knobs,
        space.seed,
        Budget {
            candidates: 16,
            time_s: None,
            stop_at_first: false,
        },
        Partition { k: 1, n: 1 },
        2,
        &|_| {},
    );
    let worst = explore::worst_failure(&tried).expect("enough command delay breaks the damping");
    let s = shrink::shrink(&target, &space.knobs, &worst.point, &worst.eval);
    let Some(KnobValue::Float(found)) = s.point.get(0) else {
        panic!("{:?}", s.point)
    };
    assert!(s.eval.failures[0].starts_with("damped"), "{:?}", s.eval);
    assert!(
        !target
            .evaluate(&[format!("{DELAY}={:?}", found - 1.0)])
            .fails
    );
}
