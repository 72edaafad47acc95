//! Scheduling a suite: in-process and lockstep tests run in parallel
//! (`--jobs`), as their results do not depend on machine load; then the
//! realtime tests run one at a time with nothing else running, because they
//! measure deadlines and must not share cores.

use std::sync::atomic::{AtomicUsize, Ordering};

use super::collect::TestCase;
use super::report::{Status, TestResult};
use super::runner::{self, RunConfig};
use rig_run::spec::Mode;

/// Run the tests: in-process and lockstep in parallel, then realtime ones
/// by one, alone. A live progress line on a terminal; one line per finished
/// test always.
pub(super) fn run_all(cases: &[TestCase], cfg: &RunConfig, jobs: usize) -> Vec<TestResult> {
    let pb = rig_run::ui::progress_bar(cases.len() as u64, "rig test");
    let (parallel, serial): (Vec<&TestCase>, Vec<&TestCase>) =
        cases.iter().partition(|c| c.mode(cfg) != Mode::Realtime);
    let (tx, rx) = crossbeam_channel::unbounded::<TestResult>();
    let mut results = Vec::with_capacity(cases.len());
    let failed = AtomicUsize::new(0);
    let passed = AtomicUsize::new(0);
    let counts = || {
        (
            passed.load(Ordering::Relaxed),
            failed.load(Ordering::Relaxed),
        )
    };
    let report = |r: TestResult, results: &mut Vec<TestResult>| {
        if r.status.is_bad() {
            failed.fetch_add(1, Ordering::Relaxed);
        } else if matches!(r.status, Status::Pass | Status::Flaky) {
            passed.fetch_add(1, Ordering::Relaxed);
        }
        pb.suspend(|| {
            println!(
                "{:>6} [{:>7.2} s] {} ({})",
                r.status.label(),
                r.duration_s,
                r.id,
                r.mode
            );
            if r.status != Status::Pass {
                for f in &r.failures {
                    println!("         {f}");
                }
            }
        });
        pb.inc(1);
        let (p, f) = counts();
        pb.set_message(rig_run::ui::suite_progress(
            p,
            f,
            &format!("last: {}", r.id),
        ));
        results.push(r);
    };
    let next = AtomicUsize::new(0);
    std::thread::scope(|scope| {
        for _ in 0..jobs.min(parallel.len()) {
            let tx = tx.clone();
            let (next, parallel) = (&next, &parallel);
            scope.spawn(move || loop {
                let i = next.fetch_add(1, Ordering::Relaxed);
                let Some(case) = parallel.get(i) else { break };
                let r = if hil_bus::shutdown::requested() {
                    interrupted(case, cfg)
                } else {
                    runner::run_test(case, cfg)
                };
                if tx.send(r).is_err() {
                    break;
                }
            });
        }
        drop(tx);
        for r in rx.iter() {
            report(r, &mut results);
        }
    });
    for case in serial {
        let (p, f) = counts();
        pb.set_message(rig_run::ui::suite_progress(
            p,
            f,
            &format!("running {} (realtime)", case.id),
        ));
        let r = if hil_bus::shutdown::requested() {
            interrupted(case, cfg)
        } else {
            runner::run_test(case, cfg)
        };
        report(r, &mut results);
    }
    pb.finish_and_clear();
    results
}

fn interrupted(case: &TestCase, cfg: &RunConfig) -> TestResult {
    TestResult {
        id: case.id.clone(),
        index: case.index,
        scenario: case.scenario.clone(),
        controller: case.controller.clone(),
        mode: case.mode(cfg).name().into(),
        status: Status::Skip,
        duration_s: 0.0,
        run_dir: None,
        failures: vec!["not run: interrupted (Ctrl-C)".into()],
        checks: vec![],
        metrics: serde_json::Value::Null,
        attempts: vec![],
        worst_margin: None,
        margins: vec![],
        against: None,
    }
}
