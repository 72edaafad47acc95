//! The 10 s tip-in closed loop in-process (plant 1 kHz, actuator 1 kHz,
//! controller 100 Hz, no IPC). Target (SPEC §12): ≤ 20 ms per run.
//! Baseline in the same run: 10 000 bare plant ticks (the loop's floor).
use criterion::{criterion_group, criterion_main, Criterion};
use rig_run::spec::RunSpec;

fn bench(c: &mut Criterion) {
    let spec = RunSpec::resolve("tip-in", Some("gain-scheduled"), &[]).unwrap();
    let mut g = c.benchmark_group("tip_in_10s");
    g.sample_size(20);
    g.bench_function("closed_loop_inprocess", |b| {
        b.iter(|| rig_run::inprocess::run(&spec, 1).unwrap())
    });
    g.bench_function("plant_only_baseline", |b| {
        b.iter(|| {
            let mut t = plant_rt::PlantTask::new(&spec.params, &spec.drive, 1).unwrap();
            while !t.done() {
                t.advance();
            }
            t.tick()
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
