//! The plant tick through an FMU against the native tick, in one run (the
//! ratio is the figure): a tip-in's plant task stepped as the loops step it
//! (sample, state, advance) on the rig's driveline, and on the same driveline
//! exported as an FMU (`write_fmu` around the cdylib beside this bench) and
//! imported through the `fmi` crate.
//!
//!   cargo bench -p plant-fmu --bench fmu_tick

use criterion::{criterion_group, criterion_main, Criterion};
use plant_fmu::import::FmuSource;
use plant_fmu::{plant_task, AnyPlant};
use plant_rt::{DriveScenario, DrivelineParams, PlantTask, TorqueProfile};

fn scenario() -> DriveScenario {
    DriveScenario {
        gear: 2,
        duration_s: 3600.0,
        initial_speed_mps: None,
        road_gradient_rad: 0.0,
        engine_torque: TorqueProfile(vec![[0.5, 10.0], [0.6, 90.0]]),
    }
}

/// One plant tick as the loops run it.
fn tick(task: &mut PlantTask<AnyPlant>) {
    let s = task.sensors(0);
    let p = task.state(0);
    task.advance();
    std::hint::black_box((s, p));
}

fn bench(c: &mut Criterion) {
    let params = DrivelineParams::default();
    let dir = tempfile::tempdir().unwrap();
    let fmu = dir.path().join("driveline.fmu");
    let exe = std::env::current_exe().unwrap();
    let binary = plant_fmu::export::find_binary(&exe)
        .expect("libclutch_driveline.so beside the bench (cargo build --release -p driveline-fmu)");
    plant_fmu::export::write_fmu(
        &fmu,
        &binary,
        plant_fmu::export::FmiVersion::V2,
        plant_fmu::export::Variant::Plant,
        "2026-01-01T00:00:00Z",
    )
    .unwrap();
    let source = FmuSource {
        path: fmu,
        map: Default::default(),
        params: Default::default(),
    };
    let (mut native, _) = plant_task(&params, &scenario(), None, 1).unwrap();
    let (mut through_fmu, _) = plant_task(&params, &scenario(), Some(&source), 1).unwrap();
    let mut g = c.benchmark_group("plant_tick");
    g.bench_function("native", |b| b.iter(|| tick(&mut native)));
    g.bench_function("fmu", |b| b.iter(|| tick(&mut through_fmu)));
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
