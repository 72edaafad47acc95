//! `rig search` throughput (issue 21): candidates per second of a search on
//! every core, against its limit in the same run — one plain in-process run
//! (`cli::run_inprocess` of the same tip-in, no verdict) per core at a time.
//! The ratio says what the search itself costs: judging, bookkeeping,
//! threads. Run: `cargo bench -p rigs --bench search`.

use std::time::Instant;

use rig_tools::search::explore::Budget;
use rig_tools::search::load;
use rig_tools::search::strategy;
use rig_tools::suite::partition::Partition;

const SCENARIO: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/search/tip-in-budget.toml");

fn main() {
    let budget: usize = std::env::var("SEARCH_BENCH_BUDGET")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(200);
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let (target, space) = load(SCENARIO, None, &[]).unwrap();

    // Baseline: plain in-process runs of the unperturbed scenario, one thread.
    let spec = target.spec(&[]).unwrap();
    let plain_n = 40;
    rig_run::pipeline::run_inprocess(&spec).unwrap();
    let t0 = Instant::now();
    for _ in 0..plain_n {
        std::hint::black_box(rig_run::pipeline::run_inprocess(&spec).unwrap());
    }
    let plain_s = t0.elapsed().as_secs_f64() / plain_n as f64;

    // One candidate, one thread: run + summary + verdict.
    let t0 = Instant::now();
    for _ in 0..plain_n {
        std::hint::black_box(target.evaluate(&[]));
    }
    let candidate_s = t0.elapsed().as_secs_f64() / plain_n as f64;

    // The search on every core.
    let t0 = Instant::now();
    let (tried, _) = strategy::search(
        strategy::Strategy::Guided,
        &target,
        &space.knobs,
        space.seed,
        Budget {
            candidates: budget,
            time_s: None,
            stop_at_first: false,
        },
        Partition { k: 1, n: 1 },
        cores,
        &|_| {},
    );
    let search_s = t0.elapsed().as_secs_f64();
    let rate = tried.len() as f64 / search_s;
    let limit = cores as f64 / plain_s;
    println!(
        "rig search throughput, {} ({} knobs), {cores} cores",
        SCENARIO.rsplit('/').next().unwrap(),
        space.knobs.len()
    );
    println!(
        "  plain in-process run (baseline)  {:>8.2} ms",
        plain_s * 1e3
    );
    println!(
        "  one candidate, one thread        {:>8.2} ms  ({:.2}x the plain run)",
        candidate_s * 1e3,
        candidate_s / plain_s
    );
    println!(
        "  search, {budget} candidates, {cores} threads  {rate:>8.1} candidates/s  (limit {limit:.1}/s: {:.2} of it)",
        rate / limit
    );
}
