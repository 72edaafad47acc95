use std::path::Path;

use hil_core::msg::{ActuatorState, ClutchCommand, ControllerState, Header, PlantState, Sensors};
use hil_core::signals;

use super::csv::*;
use super::font::*;
use super::plot::*;
use crate::trace::RunTrace;

const TICKS: u64 = 400;

fn hdr(tick: u64) -> Header {
    Header {
        session_id: 7,
        tick,
        sim_time_ns: tick * 1_000_000,
        plant_stamp_ns: 0,
        sent_ns: 0,
        ..Default::default()
    }
}

/// 400 ms of a synthetic tip-in at 100 ms with a decaying 8 Hz shuffle;
/// `damped` shrinks the oscillation and dips the clamp force.
fn synthetic(damped: bool) -> RunTrace {
    let mut t = RunTrace::default();
    let amp = if damped { 0.3 } else { 1.0 };
    let mut work = 0.0;
    for k in 0..TICKS {
        let time = k as f64 * 1e-3;
        let after = (time - 0.1).max(0.0);
        let on = if time >= 0.1 { 1.0 } else { 0.0 };
        let accel = on
            * (1.5
                + amp
                    * 1.2
                    * (-after * 6.0).exp()
                    * (2.0 * std::f64::consts::PI * 8.0 * after).sin());
        let clamp = if damped && on > 0.0 && after < 0.15 {
            2500.0
        } else {
            4000.0
        };
        let torque =
            20.0 + on * 60.0 + amp * 15.0 * (-after * 5.0).exp() * (50.0 * after).sin() * on;
        if damped && on > 0.0 && after < 0.15 {
            work += 5.0;
        }
        t.plant.push(PlantState {
            header: hdr(k),
            vehicle_accel_mps2: accel,
            clutch_friction_torque_nm: torque,
            clutch_work_j: work,
            clamp_force_n: clamp,
            engine_speed_rad_s: 150.0 + k as f64 / 3.0,
            tire_slip: -1.0e-300,
            clutch_stuck: (k % 2) as u32,
            ..Default::default()
        });
        t.sensors.push(Sensors {
            header: hdr(k),
            engine_torque_demand_nm: 20.0 + 80.0 * on,
            gear: 2,
            ..Default::default()
        });
        t.actuator.push(ActuatorState {
            header: hdr(k),
            clamp_force_n: clamp,
            clamp_force_cmd_n: clamp,
            command_age_s: (k % 10) as f64 * 1e-3,
            ..Default::default()
        });
        if k % 10 == 0 {
            t.controller.push(ControllerState {
                header: hdr(k),
                gain: 600.0 + k as f64 / 3.0,
                clamp_force_cmd_n: clamp,
                mode: if on > 0.0 { 1 } else { 0 },
                ..Default::default()
            });
            t.command.push(ClutchCommand {
                header: hdr(k),
                clamp_force_cmd_n: clamp,
                ..Default::default()
            });
        }
    }
    t
}

fn read_rows(path: &Path) -> Vec<Vec<String>> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect()
}

fn col(rows: &[Vec<String>], name: &str) -> usize {
    rows[0]
        .iter()
        .position(|h| h == name)
        .unwrap_or_else(|| panic!("no column {name:?} in {:?}", rows[0]))
}

#[test]
fn csv_has_unit_headers_equal_columns_and_one_row_per_tick() {
    let dir = tempfile::tempdir().unwrap();
    let trace = synthetic(true);
    let paths = write_csv(&trace, dir.path()).unwrap();
    assert_eq!(
        paths,
        vec![dir.path().join(PLANT_CSV), dir.path().join(CONTROLLER_CSV)]
    );

    let plant = read_rows(&paths[0]);
    let n_cols = 2
        + signals::PLANT
            .iter()
            .map(|g| g.signals.len())
            .sum::<usize>()
        + signals::SENSORS.signals.len()
        + signals::ACTUATOR.signals.len();
    assert_eq!(plant.len() as u64, TICKS + 1, "header + one row per tick");
    assert!(
        plant.iter().all(|r| r.len() == n_cols),
        "every row has {n_cols} columns"
    );
    assert_eq!(plant[0][0], "time [s]");
    assert_eq!(plant[0][1], "tick [-]");
    for name in [
        "vehicle_accel [m/s²]",
        "clamp_force [N]",
        "clutch_friction_torque [Nm]",
        "clutch_work [J]",
        "engine_speed [rad/s]",
        "sensor_engine_torque_demand [Nm]",
        "sensor_gear [-]",
        "actuator_clamp_force [N]",
        "actuator_command_age [s]",
    ] {
        col(&plant, name);
    }
    assert_eq!(plant[0].join(","), plant_csv_header());
    // Every header cell is "name [unit]" and unique.
    let mut seen = std::collections::HashSet::new();
    for h in &plant[0] {
        assert!(h.ends_with(']') && h.contains(" ["), "{h:?}");
        assert!(seen.insert(h.clone()), "duplicate column {h:?}");
    }

    let ctrl = read_rows(&paths[1]);
    let n_ctrl = 2 + signals::CONTROLLER.signals.len() + signals::COMMAND.signals.len();
    assert_eq!(ctrl.len(), trace.controller.len() + 1);
    assert_eq!(ctrl.len() as u64, TICKS / 10 + 1);
    assert!(ctrl.iter().all(|r| r.len() == n_ctrl));
    assert_eq!(ctrl[0].join(","), controller_csv_header());
    col(&ctrl, "gain [Nm/(rad/s²)]");
    col(&ctrl, "cmd_clamp_force_cmd [N]");
    assert_eq!(ctrl[3][1], "20");
    assert_eq!(ctrl[3][0], "0.02");
}

#[test]
fn csv_values_round_trip_exactly() {
    let dir = tempfile::tempdir().unwrap();
    let trace = synthetic(false);
    let paths = write_csv(&trace, dir.path()).unwrap();
    let rows = read_rows(&paths[0]);
    let (ia, ie, is, it, iw) = (
        col(&rows, "vehicle_accel [m/s²]"),
        col(&rows, "engine_speed [rad/s]"),
        col(&rows, "clutch_stuck [0/1]"),
        col(&rows, "tire_slip [-]"),
        col(&rows, "time [s]"),
    );
    for (k, p) in trace.plant.iter().enumerate() {
        let r = &rows[k + 1];
        assert_eq!(r[1], k.to_string());
        assert_eq!(
            r[ia].parse::<f64>().unwrap().to_bits(),
            p.vehicle_accel_mps2.to_bits(),
            "row {k}"
        );
        assert_eq!(
            r[ie].parse::<f64>().unwrap().to_bits(),
            p.engine_speed_rad_s.to_bits(),
            "row {k}"
        );
        assert_eq!(r[it].parse::<f64>().unwrap(), -1.0e-300);
        assert_eq!(r[is], p.clutch_stuck.to_string());
        assert_eq!(r[iw].parse::<f64>().unwrap(), k as f64 / 1000.0);
    }
    assert_eq!(rows[1 + 1][iw], "0.001");
    assert_eq!(rows[333 + 1][ie], (150.0 + 333.0 / 3.0_f64).to_string());
}

#[test]
fn csv_leaves_missing_samples_empty() {
    let dir = tempfile::tempdir().unwrap();
    let mut trace = synthetic(false);
    trace.sensors.retain(|s| s.header.tick % 3 != 0);
    trace.actuator.truncate(100);
    let paths = write_csv(&trace, dir.path()).unwrap();
    let rows = read_rows(&paths[0]);
    assert_eq!(rows.len() as u64, TICKS + 1);
    assert!(rows.iter().all(|r| r.len() == rows[0].len()));
    let ig = col(&rows, "sensor_gear [-]");
    let ia = col(&rows, "actuator_clamp_force [N]");
    assert_eq!(rows[1 + 3][ig], "");
    assert_eq!(rows[1 + 4][ig], "2");
    assert_eq!(rows[1 + 99][ia], "4000");
    assert_eq!(rows[1 + 100][ia], "");
}

fn png_size(path: &Path) -> (u32, u32) {
    let b = std::fs::read(path).unwrap();
    assert!(b.len() > 1000, "PNG suspiciously small: {} bytes", b.len());
    assert_eq!(&b[..8], b"\x89PNG\r\n\x1a\n", "PNG signature");
    assert_eq!(&b[12..16], b"IHDR");
    let be = |o: usize| u32::from_be_bytes(b[o..o + 4].try_into().unwrap());
    (be(16), be(20))
}

#[test]
fn run_figure_renders() {
    let dir = tempfile::tempdir().unwrap();
    let (none, ctrl) = (synthetic(false), synthetic(true));
    let path = dir.path().join("figs/tip_in.png");
    plot_run(
        &path,
        "tip-in: with vs without controller",
        &[("none", &none), ("gain-scheduled", &ctrl)],
        &PlotOptions::full(),
    )
    .unwrap();
    assert_eq!(png_size(&path), RUN_FIGURE_PX);

    let opts = PlotOptions::around_event(&none, 0.05, 0.2);
    assert_eq!(
        opts,
        PlotOptions {
            t_from_s: Some(0.1 - 0.05),
            t_to_s: Some(0.1 + 0.2)
        }
    );
    let path2 = dir.path().join("window.png");
    plot_run(&path2, "window", &[("none", &none)], &opts).unwrap();
    assert_eq!(png_size(&path2), RUN_FIGURE_PX);

    if let Ok(keep) = std::env::var("EXPORT_KEEP_PNG") {
        std::fs::copy(&path, Path::new(&keep).join("run.png")).unwrap();
    }
    assert!(plot_run(&path, "x", &[], &PlotOptions::full()).is_err());
    let bad = PlotOptions {
        t_from_s: Some(1.0),
        t_to_s: Some(0.5),
    };
    assert!(plot_run(&path, "x", &[("none", &none)], &bad).is_err());
}

#[test]
fn sweep_figure_renders() {
    let dir = tempfile::tempdir().unwrap();
    let pts: Vec<(f64, f64, f64)> = [1200.0, 200.0, 600.0, 400.0, 800.0, 1000.0]
        .iter()
        .map(|&k| {
            (
                k,
                (k - 500.0f64).max(0.0) / 20.0,
                4000.0 / (1.0 + k / 300.0),
            )
        })
        .chain([(1400.0, f64::NAN, 900.0)])
        .collect();
    let path = dir.path().join("gain_sweep.png");
    plot_sweep(
        &path,
        "fig. 20: constant-gain linear controller",
        "gain K [Nm/(rad/s²)]",
        &pts,
        ("overshoot [%]", "clutch work [J]"),
    )
    .unwrap();
    assert_eq!(png_size(&path), SWEEP_FIGURE_PX);
    if let Ok(keep) = std::env::var("EXPORT_KEEP_PNG") {
        std::fs::copy(&path, Path::new(&keep).join("sweep.png")).unwrap();
    }
    assert!(plot_sweep(&path, "x", "k", &[], ("a", "b")).is_err());
}

#[test]
fn decimation_keeps_extremes_and_bounds_size() {
    let pts: Vec<(f64, f64)> = (0..10_000)
        .map(|i| (i as f64, if i == 4321 { 99.0 } else { (i as f64).sin() }))
        .collect();
    let d = decimate(pts.clone(), 1000);
    assert!(d.len() <= 1002 && d.len() >= 500, "{}", d.len());
    assert!(d.contains(&(4321.0, 99.0)));
    assert!(d.windows(2).all(|w| w[0].0 < w[1].0), "time order");
    assert_eq!(decimate(pts[..10].to_vec(), 1000), pts[..10].to_vec());
}

#[test]
fn ranges_are_never_empty() {
    assert_eq!(padded_range([].into_iter()), (0.0, 1.0));
    let (a, b) = padded_range([4000.0, 4000.0].into_iter());
    assert!(a < 4000.0 && b > 4000.0);
    let (a, b) = padded_range([0.0, f64::NAN, 10.0].into_iter());
    assert!(a < 0.0 && b > 10.0);
}

#[test]
fn run_panels_name_schema_signals() {
    let labels: Vec<String> = RUN_PANELS.iter().map(RunPanel::ylabel).collect();
    assert_eq!(labels[0], "acceleration [m/s²]");
    assert_eq!(labels[3], "clamp force [N]");
}

#[test]
fn captions_drop_units() {
    assert_eq!(without_unit("clutch work [J]"), "clutch work");
    assert_eq!(without_unit("gain K [Nm/(rad/s²)]"), "gain K");
    assert_eq!(without_unit("gain"), "gain");
}

#[test]
fn font_is_found() {
    let p = ensure_font().unwrap();
    assert!(p.exists());
}

/// A trace of `n` ticks whose every row differs (several of the writer's
/// blocks per entity, so the streamed export merges blocks).
fn long_trace(n: u64) -> RunTrace {
    let mut t = RunTrace::default();
    for k in 0..n {
        let x = k as f64;
        t.plant.push(PlantState {
            header: hdr(k),
            vehicle_accel_mps2: (x * 0.01).sin(),
            engine_speed_rad_s: 150.0 + x / 7.0,
            clutch_work_j: x * 0.5,
            ..Default::default()
        });
        t.sensors.push(Sensors {
            header: hdr(k),
            engine_speed_rad_s: 150.0 + x / 7.0 + 0.25,
            gear: 2,
            ..Default::default()
        });
        t.actuator.push(ActuatorState {
            header: hdr(k),
            clamp_force_n: 4000.0 - x,
            ..Default::default()
        });
        if k % 10 == 0 {
            t.controller.push(ControllerState {
                header: hdr(k),
                gain: 600.0 + x,
                mode: (k / 10 % 4) as u32,
                ..Default::default()
            });
            t.command.push(ClutchCommand {
                header: hdr(k),
                clamp_force_cmd_n: 4000.0 - x,
                ..Default::default()
            });
        }
    }
    t
}

/// Every group, channel, unit and value of an MDF 4 file, as text.
fn mdf4_contents(path: &Path) -> Vec<String> {
    let mdf = mdf4_rs::MDF::from_file(path.to_str().unwrap()).unwrap();
    let mut out = Vec::new();
    for g in mdf.channel_groups() {
        out.push(format!("group {:?}", g.name().unwrap()));
        for c in g.channels() {
            out.push(format!(
                "{:?} [{:?}] {:?}",
                c.name().unwrap(),
                c.unit().unwrap(),
                c.values().unwrap()
            ));
        }
    }
    out
}

#[test]
fn the_streamed_mdf4_export_equals_the_decoded_one() {
    let dir = tempfile::tempdir().unwrap();
    let rrd = dir.path().join("trace.rrd");
    crate::trace::write_rrd(&long_trace(2600), &rrd, "7", "export test", None, false).unwrap();
    let streamed = dir.path().join("streamed.mf4");
    let groups = super::mdf4::export_run(&rrd, &streamed).unwrap();
    assert!(groups.len() >= 4, "{groups:?}");
    let decoded = dir.path().join("decoded.mf4");
    let t = viewer::rrd::read_trace(&rrd).unwrap();
    let header = super::mdf4::Header {
        recording_name: t.recording_name.clone().unwrap(),
        ..Default::default()
    };
    assert_eq!(
        super::mdf4::write_mdf4(&t, &header, &decoded).unwrap(),
        groups
    );
    let (a, b) = (mdf4_contents(&streamed), mdf4_contents(&decoded));
    assert_eq!(a.len(), b.len());
    for (x, y) in a.iter().zip(&b) {
        assert_eq!(x, y);
    }
    assert!(
        a.iter().any(|l| l.contains("vehicle.vehicle_accel")),
        "{a:?}"
    );
    // The spool is gone with the export.
    let left: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with(".mdf4-spool"))
        .collect();
    assert!(left.is_empty(), "{left:?}");
}
