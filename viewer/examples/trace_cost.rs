//! Cost of the logger: writes SECONDS (default 60) of a synthetic run —
//! PlantState, Sensors and ActuatorState at 1 kHz, ControllerState and
//! ClutchCommand at 100 Hz, three TimingReports at 1 Hz — flushing once per
//! simulated second as the viewer does, then reports process CPU time (all
//! threads: ours, the SDK's batcher and the file writer/compressor) per
//! second of trace, and the file size per minute.
//!
//! With BASELINE_ROWS, the same trace is also written with that many rows
//! per block (the baseline), alternating three times with the default
//! ([`viewer::trace::DEFAULT_BLOCK_ROWS`]), and the CPU ratio is printed.
//! With `copies` instead, the baseline is the trace with the paper figures'
//! copies of their series (the default), against the trace without them
//! (`[trace] figure_copies = false`): the CPU and size ratios.
//!
//! ```text
//! cargo run --release --workspace --example trace_cost -- [SECONDS] [OUT.rrd] [BASELINE_ROWS | copies]
//! ```

use std::time::Instant;

use hil_core::msg::{
    ActuatorState, ClutchCommand, ControllerState, Header, PlantState, Sensors, TimingReport,
};
use hil_core::topology::TaskId;
use viewer::trace::{TraceOptions, DEFAULT_BLOCK_ROWS};
use viewer::TraceWriter;

/// CPU time of the whole process [s] (CLOCK_PROCESS_CPUTIME_ID).
fn process_cpu_s() -> f64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: valid clock id and a valid pointer to a timespec.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_PROCESS_CPUTIME_ID, &mut ts) };
    assert_eq!(rc, 0, "clock_gettime");
    ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
}

fn main() -> anyhow::Result<()> {
    let mut args = std::env::args().skip(1);
    let seconds: u64 = args.next().map(|s| s.parse()).transpose()?.unwrap_or(60);
    let dir = tempfile::tempdir()?;
    let path = args
        .next()
        .map_or_else(|| dir.path().join("trace.rrd"), Into::into);
    let baseline = args.next();
    if baseline.as_deref() == Some("copies") {
        return copies_against_none(seconds, &path);
    }
    let baseline_rows: Option<usize> = baseline.map(|s| s.parse()).transpose()?;
    let Some(baseline_rows) = baseline_rows else {
        write(seconds, &path, DEFAULT_BLOCK_ROWS, true, true)?;
        return Ok(());
    };
    let mut ratios = Vec::new();
    for _ in 0..3 {
        let (base, _) = write(seconds, &path, baseline_rows, true, false)?;
        let (new, _) = write(seconds, &path, DEFAULT_BLOCK_ROWS, true, false)?;
        println!(
            "blocks of {baseline_rows} rows: CPU {base:.3} s; of {DEFAULT_BLOCK_ROWS}: {new:.3} s"
        );
        ratios.push(new / base);
    }
    ratios.sort_by(f64::total_cmp);
    println!(
        "CPU ratio {DEFAULT_BLOCK_ROWS} / {baseline_rows} rows per block: median {:.2} (min {:.2}, max {:.2})",
        ratios[1], ratios[0], ratios[2]
    );
    Ok(())
}

/// The trace without the figure copies against with them (the baseline),
/// alternating three times: CPU and file size, as ratios.
fn copies_against_none(seconds: u64, path: &std::path::Path) -> anyhow::Result<()> {
    let (mut cpu, mut size) = (Vec::new(), Vec::new());
    for _ in 0..3 {
        let (base_cpu, base_bytes) = write(seconds, path, DEFAULT_BLOCK_ROWS, true, false)?;
        let (new_cpu, new_bytes) = write(seconds, path, DEFAULT_BLOCK_ROWS, false, false)?;
        println!(
            "with copies: CPU {base_cpu:.3} s, {base_bytes} bytes; without: CPU {new_cpu:.3} s, {new_bytes} bytes"
        );
        cpu.push(new_cpu / base_cpu);
        size.push(new_bytes as f64 / base_bytes as f64);
    }
    for v in [&mut cpu, &mut size] {
        v.sort_by(f64::total_cmp);
    }
    println!(
        "without / with the figure copies: CPU median {:.2} (min {:.2}, max {:.2}), size {:.3}",
        cpu[1], cpu[0], cpu[2], size[1]
    );
    Ok(())
}

/// Writes the synthetic trace with `block_rows` rows per block, with or
/// without the figure copies; returns the process CPU time it took [s] and
/// the file's size [bytes].
fn write(
    seconds: u64,
    path: &std::path::Path,
    block_rows: usize,
    figure_copies: bool,
    report: bool,
) -> anyhow::Result<(f64, u64)> {
    // A smooth signal: realistic for compression (the real plant is smooth too).
    let sig = |k: u64, f: u32| {
        (k as f64 * 1e-3 * (1.0 + f64::from(f) * 0.37)).sin() * (1.0 + f64::from(f))
    };

    let cpu0 = process_cpu_s();
    let wall0 = Instant::now();
    let mut w = TraceWriter::with_options(
        path,
        "trace-cost",
        TraceOptions {
            block_rows,
            figure_copies,
            ..Default::default()
        },
    )?;
    let mut max_flush_s = 0.0_f64;
    for k in 0..seconds * 1000 {
        let header = Header {
            session_id: 1,
            tick: k,
            sim_time_ns: k * 1_000_000,
            plant_stamp_ns: k,
            sent_ns: k,
            ..Default::default()
        };
        let f = |i| sig(k, i);
        w.plant_state(&PlantState {
            header,
            engine_torque_nm: f(0),
            engine_speed_rad_s: f(1),
            clutch_disc_speed_rad_s: f(2),
            clutch_slip_speed_rad_s: f(3),
            clutch_friction_torque_nm: f(4),
            clutch_capacity_nm: f(5),
            clamp_force_n: f(6),
            damper_twist_rad: f(7),
            damper_torque_nm: f(8),
            transmission_speed_rad_s: f(9),
            shaft_twist_rad: f(10),
            shaft_torque_nm: f(11),
            wheel_speed_rad_s: f(12),
            tire_slip: f(13),
            tire_force_n: f(14),
            vehicle_speed_mps: f(15),
            vehicle_accel_mps2: f(16),
            vehicle_position_m: f(17),
            clutch_work_j: f(18),
            clutch_slip_angle_rad: f(19),
            clutch_stuck: u32::from(f(20) > 0.0),
            backlash_contact: 1,
            overrun: 0,
            _pad: 0,
            ..Default::default()
        })?;
        w.sensors(&Sensors {
            header,
            engine_speed_rad_s: f(21),
            wheel_speed_rad_s: f(22),
            vehicle_speed_mps: 10.0,
            engine_torque_demand_nm: f(23),
            engine_torque_nm: f(24),
            road_gradient_rad: 0.0,
            gear: 2,
            _pad: 0,
        })?;
        w.actuator(&ActuatorState {
            header,
            clamp_force_n: f(25),
            clamp_force_cmd_n: f(26),
            command_age_s: 0.004,
            command_stamp_ns: 0,
            failsafe: 0,
            overrun: 0,
            ..Default::default()
        })?;
        if k % 10 == 0 {
            w.controller(&ControllerState {
                header,
                desired_accel_mps2: f(27),
                measured_accel_mps2: f(28),
                gain: 3.0,
                clutch_torque_limit_nm: f(29),
                clamp_force_cmd_n: f(30),
                engine_torque_limit_nm: 0.0,
                mode: 1,
                overrun: 0,
                sensor_tick: k.saturating_sub(1),
                repeated_samples: 0,
                late_samples: 0,
            })?;
            w.command(&ClutchCommand {
                header,
                clamp_force_cmd_n: f(30),
                engine_torque_limit_nm: 0.0,
                engine_limit_active: 0,
                _pad: 0,
                ..Default::default()
            })?;
        }
        if k % 1000 == 999 {
            for p in [TaskId::Plant, TaskId::Actuator, TaskId::Controller] {
                w.timing(&TimingReport {
                    header,
                    process: p as u32,
                    cycles: k + 1,
                    ..Default::default()
                })?;
            }
            let t = Instant::now();
            w.flush()?; // once per simulated second, as the viewer does
            max_flush_s = max_flush_s.max(t.elapsed().as_secs_f64());
        }
    }
    let counts = w.finish()?;
    let (wall, cpu) = (wall0.elapsed().as_secs_f64(), process_cpu_s() - cpu0);
    let bytes = std::fs::metadata(path)?.len();
    let s = seconds as f64;
    if !report {
        return Ok((cpu, bytes));
    }
    println!(
        "trace: {} s, {} plant rows, {:?}",
        seconds, counts.plant, counts
    );
    println!("wall {:.3} s, CPU {:.3} s (all threads)", wall, cpu);
    println!(
        "CPU per second of trace: {:.2} ms ({:.2} % of one core at real time)",
        cpu / s * 1e3,
        cpu / s * 100.0
    );
    println!("longest flush(): {:.2} ms", max_flush_s * 1e3);
    println!(
        "file {} bytes = {:.2} MiB per minute of trace",
        bytes,
        bytes as f64 / s * 60.0 / (1024.0 * 1024.0)
    );
    Ok((cpu, bytes))
}
