//! Every registered law steps without allocating: the ECU through a tip-in
//! and a tip-out (idle, active, hand-back, idle again), both ECUs
//! (`controller.ecu`), counted by the counting allocator. The law's box is
//! made once, in `Ecu::new`, outside the counted loop.

use controller_rt::{ControllerKind, ControllerParams, Ecu, EcuInputs, EcuMode, EcuPhases};
use driveline::DrivelineParams;

#[global_allocator]
static ALLOC: hil_core::alloc_count::CountingAllocator = hil_core::alloc_count::CountingAllocator;

#[test]
fn no_law_allocates_per_step() {
    assert!(hil_core::alloc_count::is_installed());
    let plant = DrivelineParams::default();
    for ecu in [EcuPhases::Rig, EcuPhases::Paper] {
        let p = ControllerParams {
            ecu,
            ..Default::default()
        };
        for kind in ControllerKind::ALL {
            let mut e = Ecu::new(kind, &p, &plant, 2).unwrap();
            let mut modes = [false; 4];
            let before = hil_core::alloc_count::thread_allocations();
            for k in 0..1200 {
                let t = k as f64 * 0.01;
                // Tip-in at 1 s, tip-out at 7 s (800 Nm/s).
                let demand = 10.0 + 80.0 * ((t - 1.0) / 0.1).clamp(0.0, 1.0)
                    - 80.0 * ((t - 7.0) / 0.1).clamp(0.0, 1.0);
                let out = e.step(&EcuInputs {
                    ecu_time_s: t,
                    sample_time_s: t,
                    engine_speed_rad_s: 250.0 + 20.0 * (3.0 * t).sin(),
                    wheel_speed_rad_s: 31.25,
                    vehicle_speed_mps: 10.0 + 0.02 * (20.0 * t).sin(),
                    engine_torque_demand_nm: demand,
                    engine_torque_nm: demand,
                    road_gradient_rad: 0.0,
                });
                modes[out.mode as usize] = true;
            }
            let n = hil_core::alloc_count::thread_allocations() - before;
            assert_eq!(
                n, 0,
                "{kind:?} ({ecu:?} ECU): {n} allocations in 1200 steps"
            );
            if kind != ControllerKind::None {
                assert!(modes[EcuMode::Active as usize], "{kind:?} never active");
            }
        }
    }
}
