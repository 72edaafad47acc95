//! `diff` on real files: identical traces are equal; a perturbed, shorter
//! trace with a missing group is reported signal by signal.

mod common;

use common::*;
use viewer::{diff, read_trace, TraceWriter};

#[test]
fn identical_traces_are_equal_and_differences_are_located() {
    let dir = tempfile::tempdir().unwrap();
    let a_path = dir.path().join("a.rrd");
    let b_path = dir.path().join("b.rrd");
    write_finished(&a_path, 2000);

    // B: 1990 ticks, vehicle_accel off by 0.5 at tick 1234, no /command.
    let mut w = TraceWriter::create(&b_path, "b").unwrap();
    for k in 0..1990 {
        let mut p = plant(k);
        if k == 1234 {
            p.vehicle_accel_mps2 += 0.5;
        }
        w.plant_state(&p).unwrap();
        w.sensors(&sensors(k)).unwrap();
        w.actuator(&actuator(k)).unwrap();
        if k % CONTROLLER_EVERY == 0 {
            w.controller(&controller(k)).unwrap();
        }
    }
    w.finish().unwrap();

    let a = read_trace(&a_path).unwrap();
    let b = read_trace(&b_path).unwrap();

    let same = diff(&a, &a, 0.0, 0.0);
    assert!(same.is_equal(), "{same}");
    assert_eq!(same.differing().count(), 0);

    let d = diff(&a, &b, 1e-9, 1e-9);
    assert!(!d.is_equal());
    let accel = d
        .series
        .iter()
        .find(|s| s.entity == "/vehicle" && s.series == "vehicle_accel [m/s²]")
        .unwrap();
    assert_eq!((accel.len_a, accel.len_b), (2000, 1990));
    assert_eq!((accel.only_in_a, accel.only_in_b), (10, 0));
    assert_eq!(accel.compared, 1990);
    assert_eq!(accel.out_of_tolerance, 1);
    let worst = accel.worst.unwrap();
    assert_eq!(worst.sim_time_ns, 1234 * PERIOD_NS as i64);
    assert!((accel.max_abs_diff - 0.5).abs() < 1e-12);

    // Unperturbed series differ only by length.
    let speed = d
        .series
        .iter()
        .find(|s| s.entity == "/vehicle" && s.series == "vehicle_speed [m/s]")
        .unwrap();
    assert_eq!((speed.out_of_tolerance, speed.max_abs_diff), (0, 0.0));
    assert!(!speed.is_equal());

    // /command and the timing groups are missing in B, nothing only in B.
    assert!(
        d.missing_in_b
            .iter()
            .any(|m| m == "/command: clamp_force_cmd [N]"),
        "{:?}",
        d.missing_in_b
    );
    // Timing reports only one side has are not compared (not a difference).
    assert!(
        d.not_compared.iter().any(|m| m == "/timing/plant"),
        "{:?}",
        d.not_compared
    );
    assert!(!d
        .missing_in_b
        .iter()
        .any(|m| m.starts_with("/timing/plant: ")));
    assert!(d.missing_in_a.is_empty());

    let text = d.to_string();
    assert!(
        text.contains("DIFF /vehicle: vehicle_accel [m/s²]"),
        "{text}"
    );
    assert!(text.contains("at 1.234000 s"), "{text}");
    assert!(
        text.contains("ONLY IN A /command: clamp_force_cmd [N]"),
        "{text}"
    );
}

/// The files compared in windows, a few at a time, give what the whole
/// traces give: equal files, a perturbed shorter one without `/command`,
/// and files cut mid-write.
#[test]
fn files_compared_in_windows_give_the_whole_traces_diff() {
    let dir = tempfile::tempdir().unwrap();
    let a_path = dir.path().join("a.rrd");
    let b_path = dir.path().join("b.rrd");
    write_finished(&a_path, 3000);
    let mut w = TraceWriter::create(&b_path, "b").unwrap();
    for k in 0..2990 {
        let mut p = plant(k);
        if k == 1234 || k == 2500 {
            p.vehicle_accel_mps2 += 0.5 + k as f64 * 1e-3;
        }
        w.plant_state(&p).unwrap();
        w.sensors(&sensors(k)).unwrap();
        w.actuator(&actuator(k)).unwrap();
        if k % CONTROLLER_EVERY == 0 {
            w.controller(&controller(k)).unwrap();
        }
        if (k + 1) % 700 == 0 {
            w.flush().unwrap();
        }
    }
    w.finish().unwrap();
    let bytes = std::fs::read(&a_path).unwrap();
    let cut_path = dir.path().join("cut.rrd");
    std::fs::write(&cut_path, &bytes[..bytes.len() * 3 / 5]).unwrap();
    let pairs = [
        (&a_path, &a_path),
        (&a_path, &b_path),
        (&b_path, &a_path),
        (&a_path, &cut_path),
    ];
    for (x, y) in pairs {
        let whole = diff(&read_trace(x).unwrap(), &read_trace(y).unwrap(), 1e-9, 1e-9);
        for rows in [400, 5000, 1_000_000] {
            let windowed = viewer::diff::diff_files_windowed(x, y, 1e-9, 1e-9, rows).unwrap();
            assert_eq!(
                windowed,
                whole,
                "{} vs {}, {rows} rows",
                x.display(),
                y.display()
            );
        }
    }
    let d = viewer::diff_files(&a_path, &b_path, 0.0, 0.0).unwrap();
    assert!(!d.is_equal());
    assert!(viewer::diff_files(&a_path, &a_path, 0.0, 0.0)
        .unwrap()
        .is_equal());
}
