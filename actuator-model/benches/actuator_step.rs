//! One 1 ms actuator step, and a command + step pair.
use actuator_model::{ActuatorParams, ClutchActuator};
use criterion::{black_box, criterion_group, criterion_main, Criterion};

fn bench(c: &mut Criterion) {
    let p = ActuatorParams::default();
    let mut a = ClutchActuator::new(&p, 4000.0, 4000.0).unwrap();
    let mut t: f64 = 0.0;
    c.bench_function("actuator_step_1ms", |b| {
        b.iter(|| {
            t += 1e-3;
            a.command(black_box(2000.0 + (t * 10.0).sin() * 1000.0), t);
            black_box(a.step(t))
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
