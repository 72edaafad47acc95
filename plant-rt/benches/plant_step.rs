//! One 1 ms plant tick of the full nonlinear driveline (10 RK4 steps of
//! 0.1 ms), next to a baseline measured in the same run: one tick of the
//! rigid 3-state simplification (all four model switches) through the same
//! code path. Target (SPEC §12): ≤ 2 µs per full tick.
use criterion::{black_box, criterion_group, criterion_main, Criterion};
use plant_rt::params::{apply_override, DrivelineParams};
use plant_rt::{driveline_at, OperatingPoint, PlantInputs};

fn driveline(sets: &[&str]) -> plant_rt::Driveline {
    let mut doc = DrivelineParams::default_value();
    for s in sets {
        apply_override(&mut doc, s).unwrap();
    }
    let p = DrivelineParams::from_value(doc).unwrap();
    let op = OperatingPoint {
        gear: 2,
        engine_torque_nm: 10.0,
        vehicle_speed_mps: Some(11.0),
        road_gradient_rad: 0.0,
        clamp_force_n: 4000.0,
    };
    driveline_at(&p, &op).unwrap().0
}

fn bench(c: &mut Criterion) {
    let u = PlantInputs {
        engine_torque_nm: 90.0,
        clamp_force_n: 3000.0,
        road_gradient_rad: 0.0,
    };
    let mut full = driveline(&[]);
    c.bench_function("plant_tick_full_nonlinear_1ms", |b| {
        b.iter(|| full.step(black_box(&u)))
    });
    let mut rigid = driveline(&[
        "model.clutch=rigid",
        "model.backlash=off",
        "model.tire=rigid",
        "model.resistance=off",
    ]);
    c.bench_function("plant_tick_rigid_3state_baseline_1ms", |b| {
        b.iter(|| rigid.step(black_box(&u)))
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
