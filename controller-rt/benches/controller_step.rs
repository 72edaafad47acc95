//! One 100 Hz ECU step of each controller during an active transient.
use controller_rt::{ControllerKind, ControllerParams, Ecu, EcuInputs};
use criterion::{black_box, criterion_group, criterion_main, Criterion};
use driveline::DrivelineParams;

fn bench(c: &mut Criterion) {
    let plant = DrivelineParams::default();
    for kind in [
        ControllerKind::GainScheduled,
        ControllerKind::RuleBased,
        ControllerKind::InputShaping,
    ] {
        let mut ecu = Ecu::new(kind, &ControllerParams::default(), &plant, 2).unwrap();
        let mut k = 0u64;
        c.bench_function(&format!("controller_step_{}", kind.name()), |b| {
            b.iter(|| {
                k += 1;
                let t = k as f64 * 0.01;
                // A torque step every 3 s keeps the ECU cycling through its modes.
                let demand = if (t % 3.0) < 1.5 { 10.0 } else { 90.0 };
                let inp = EcuInputs {
                    ecu_time_s: t,
                    sample_time_s: t,
                    engine_speed_rad_s: 250.0,
                    wheel_speed_rad_s: 32.0,
                    vehicle_speed_mps: 10.0 + 0.01 * (t % 3.0),
                    engine_torque_demand_nm: demand,
                    engine_torque_nm: demand,
                    road_gradient_rad: 0.0,
                };
                black_box(ecu.step(black_box(&inp)))
            })
        });
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
