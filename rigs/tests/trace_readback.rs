//! Reading a recording back (`orchestrate::trace_from_rrd`, used for the CSV
//! and plots of IPC runs) gives exactly the trace that was written, entity by
//! entity — in particular the ECU's commands, which have rows of their own
//! (hold commands precede the first controller sample).

use rig_run::spec::RunSpec;

#[test]
fn trace_read_back_from_rrd_matches_the_written_trace_row_for_row() {
    // A 15 ms sensor delay: the ECU's first two steps (ticks 0 and 10) see no
    // sample yet and send hold commands, so /command has two more rows than
    // /controller.
    let sets: Vec<String> = [
        "drive.duration_s=0.5",
        "links.sensors_controller.delay_ms=15",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let spec = RunSpec::resolve("tip-in", Some("gain-scheduled"), &sets).unwrap();
    let written = rig_run::inprocess::run(&spec, 1).unwrap();
    assert_eq!(
        written.command.len(),
        written.controller.len() + 2,
        "the scenario must produce hold commands"
    );

    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("trace.rrd");
    rig_run::trace::write_rrd(
        &written,
        &path,
        "readback",
        "tip-in / none / inprocess / now",
        None,
        true,
    )
    .unwrap();
    let read = rig_run::trace::trace_from_rrd(&path).unwrap();

    assert_eq!(read.plant.len(), written.plant.len());
    assert_eq!(read.sensors.len(), written.sensors.len());
    assert_eq!(read.actuator.len(), written.actuator.len());
    assert_eq!(read.controller.len(), written.controller.len());
    assert_eq!(
        read.command.len(),
        written.command.len(),
        "every command, the last one included"
    );
    for (r, w) in read.command.iter().zip(&written.command) {
        assert_eq!(
            r.header.tick, w.header.tick,
            "command rows keep their own ticks"
        );
        assert_eq!(
            r.clamp_force_cmd_n, w.clamp_force_cmd_n,
            "tick {}",
            w.header.tick
        );
        assert_eq!(
            r.engine_limit_active, w.engine_limit_active,
            "tick {}",
            w.header.tick
        );
    }
    for (r, w) in read.controller.iter().zip(&written.controller) {
        assert_eq!(r.header.tick, w.header.tick);
        assert_eq!(
            r.clamp_force_cmd_n, w.clamp_force_cmd_n,
            "tick {}",
            w.header.tick
        );
        assert_eq!(
            r.desired_accel_mps2, w.desired_accel_mps2,
            "tick {}",
            w.header.tick
        );
    }
    for (r, w) in read.plant.iter().zip(&written.plant) {
        assert_eq!(r.header.tick, w.header.tick);
        assert_eq!(
            r.vehicle_accel_mps2, w.vehicle_accel_mps2,
            "tick {}",
            w.header.tick
        );
        assert_eq!(r.clutch_work_j, w.clutch_work_j, "tick {}", w.header.tick);
    }
    for (r, w) in read.actuator.iter().zip(&written.actuator) {
        assert_eq!(r.clamp_force_n, w.clamp_force_n, "tick {}", w.header.tick);
    }
}

#[test]
fn a_recording_without_plant_data_is_an_error_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("empty.rrd");
    viewer::trace::TraceWriter::create(&path, "empty")
        .unwrap()
        .finish()
        .unwrap();
    let err = rig_run::trace::trace_from_rrd(&path)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("empty.rrd") && err.contains("/vehicle"),
        "{err}"
    );
}

/// ECU internals without the commands they go with (or the other way round)
/// is a damaged recording: an error naming the missing entity, not an empty
/// column.
#[test]
fn controller_states_without_commands_are_an_error_naming_the_entity() {
    use hil_core::msg::{ActuatorState, ControllerState, PlantState, Sensors};
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("half.rrd");
    let mut w = viewer::trace::TraceWriter::create(&path, "half").unwrap();
    for k in 0..20u64 {
        let mut p = PlantState::default();
        p.header.tick = k;
        p.header.sim_time_ns = k * 1_000_000;
        let s = Sensors {
            header: p.header,
            ..Default::default()
        };
        let a = ActuatorState {
            header: p.header,
            ..Default::default()
        };
        w.plant_state(&p).unwrap();
        w.sensors(&s).unwrap();
        w.actuator(&a).unwrap();
        if k % 10 == 0 {
            let c = ControllerState {
                header: p.header,
                ..Default::default()
            };
            w.controller(&c).unwrap();
        }
    }
    w.finish().unwrap();
    let err = rig_run::trace::trace_from_rrd(&path)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("half.rrd") && err.contains("/command"),
        "{err}"
    );
}
