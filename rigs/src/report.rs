//! Tables and reports: `rig compare` (paper Table 4 with numbers), `rig
//! sweep` (fig. 20), `rig inspect`, `rig bench`.

use std::process::ExitCode;

use serde_json::json;

use crate::claims::Claim;
use crate::cli::{BenchArgs, InspectArgs};
use crate::error::bad;
use crate::metrics::{Analysis, Metrics};
use crate::spec::Mode;

fn f(v: Option<f64>, prec: usize) -> String {
    v.map_or("–".into(), |x| format!("{x:.prec$}"))
}

/// Paper Table 4, with measured numbers instead of words.
pub fn compare_markdown(scenario: &str, mode: &str, rows: &[(String, &Analysis)]) -> String {
    let mut s = format!("# {scenario}: controllers compared ({mode})\n\n");
    s += "Acceleration metrics on the 15 Hz low-pass-filtered vehicle acceleration; wear over the whole run \
          (work split into the active phase and the hand-back); lock-up: event → clutch stuck for good.\n\n";
    s += "| controller | first p2p [m/s²] | overshoot [%] | max jerk [m/s³] | shuffle [Hz] | settling [s] | to 90 % [s] | clutch work [J] | active / hand-back [J] | slip angle [rad] | max slip [rad/s] | lock-up [s] | final slip [rad/s] | warnings |\n";
    s += "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|\n";
    for (name, a) in rows {
        let m = &a.metrics;
        let warnings = if a.warnings.is_empty() {
            "–".to_string()
        } else {
            a.warnings
                .iter()
                .map(|w| w.kind.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        };
        s += &format!(
            "| {name} | {} | {} | {} | {} | {} | {} | {:.1} | {} / {} | {:.2} | {:.1} | {} | {} | {warnings} |\n",
            f(m.accel_p2p_first_mps2, 3), f(m.accel_overshoot_pct, 1), f(m.jerk_max_mps3, 1), f(m.shuffle_freq_hz, 2),
            f(m.settling_time_s, 2), f(m.time_to_90pct_s, 3), m.clutch_work_j, f(m.clutch_work_active_j, 0), f(m.clutch_work_handback_j, 0),
            m.clutch_slip_rad, m.max_slip_speed_rad_s, f(m.lockup_time_s, 2), f(m.final_slip_rad_s, 2)
        );
    }
    let warned: Vec<String> = rows
        .iter()
        .flat_map(|(name, a)| {
            a.warnings
                .iter()
                .map(move |w| format!("- **{name}** `{}`: {}\n", w.kind, w.detail))
        })
        .collect();
    if !warned.is_empty() {
        s += "\nWarnings:\n\n";
        s += &warned.concat();
    }
    s
}

/// The claims section of `rig compare`.
pub fn claims_markdown(claims: &[Claim]) -> String {
    let mut s = String::from("\n## The paper's claims, measured\n\n");
    for c in claims {
        let mark = match c.holds {
            Some(true) => "✓",
            Some(false) => "✗",
            None => "–",
        };
        s += &format!("- {mark} {} ({}): {}\n", c.claim, c.source, c.evidence);
    }
    s
}

pub fn compare_json(
    scenario: &str,
    mode: &str,
    rows: &[(String, &Analysis)],
    claims: &[Claim],
) -> serde_json::Value {
    json!({
        "scenario": scenario,
        "mode": mode,
        "controllers": rows.iter().map(|(n, a)| json!({"controller": n, "metrics": a.metrics, "warnings": a.warnings})).collect::<Vec<_>>(),
        "claims": claims,
    })
}

pub fn sweep_json(
    scenario: &str,
    controller: &str,
    key: &str,
    mode: &str,
    points: &[(f64, &Metrics)],
) -> serde_json::Value {
    json!({
        "scenario": scenario, "controller": controller, "param": key, "mode": mode,
        "points": points.iter().map(|(v, m)| json!({"value": v, "metrics": m})).collect::<Vec<_>>(),
    })
}

pub fn sweep_markdown(
    scenario: &str,
    controller: &str,
    key: &str,
    points: &[(f64, &Metrics)],
) -> String {
    let mut s = format!("# {scenario} / {controller}: sweep of {key}\n\n");
    s += &format!("| {key} | first p2p [m/s²] | overshoot [%] | settling [s] | clutch work [J] | slip angle [rad] | max slip [rad/s] |\n");
    s += "|---:|---:|---:|---:|---:|---:|---:|\n";
    for (v, m) in points {
        s += &format!(
            "| {v} | {} | {} | {} | {:.1} | {:.2} | {:.1} |\n",
            f(m.accel_p2p_first_mps2, 3),
            f(m.accel_overshoot_pct, 1),
            f(m.settling_time_s, 2),
            m.clutch_work_j,
            m.clutch_slip_rad,
            m.max_slip_speed_rad_s
        );
    }
    s
}

/// The run spec beside a recording (`run.json` in its folder), or the
/// built-in tip-in's defaults for a bare `.rrd`.
pub fn spec_beside(trace: &std::path::Path) -> crate::spec::RunSpec {
    trace
        .parent()
        .map(|d| d.join("run.json"))
        .and_then(|p| std::fs::read_to_string(p).ok())
        .and_then(|t| serde_json::from_str(&t).ok())
        .unwrap_or_else(|| {
            crate::spec::RunSpec::resolve("tip-in", None, &[])
                .expect("the built-in tip-in resolves")
        })
}

pub fn inspect(a: &InspectArgs) -> anyhow::Result<ExitCode> {
    if !a.trace.exists() {
        return Err(bad(format!("{}: no such file", a.trace.display())));
    }
    let t = viewer::rrd::read_trace(&a.trace)
        .map_err(|e| bad(format!("{}: not a readable .rrd: {e:#}", a.trace.display())))?;
    let summary = viewer::rrd::summary(&t);
    let analysis = crate::metrics::of_recording(&t, &spec_beside(&a.trace)).ok();
    let metrics = analysis.as_ref().map(|a| &a.metrics);
    let warnings = analysis.as_ref().map(|a| &a.warnings);
    if let Some(other) = &a.diff {
        let b = viewer::rrd::read_trace(other)
            .map_err(|e| bad(format!("{}: not a readable .rrd: {e:#}", other.display())))?;
        let d = viewer::diff::diff(&t, &b, a.rel_tol, a.abs_tol);
        if a.json {
            println!(
                "{}",
                serde_json::to_string_pretty(
                    &json!({"equal": d.is_equal(), "report": d.to_string()})
                )?
            );
        } else {
            print!("{d}");
            println!(
                "{}",
                if d.is_equal() {
                    "recordings are equal within tolerance"
                } else {
                    "recordings DIFFER"
                }
            );
        }
        return Ok(if d.is_equal() {
            ExitCode::SUCCESS
        } else {
            ExitCode::from(1)
        });
    }
    if a.json {
        println!(
            "{}",
            serde_json::to_string_pretty(
                &json!({"summary": summary, "metrics": metrics, "warnings": warnings})
            )?
        );
    } else {
        print!("{summary}");
        match &metrics {
            Some(m) => {
                println!("metrics (recomputed from the recording):");
                let v = serde_json::to_value(m)?;
                for (k, val) in v.as_object().into_iter().flatten() {
                    println!("  {k:<24} {val}");
                }
            }
            None => println!("metrics: not computable (missing plant or sensor series)"),
        }
        match warnings {
            Some(w) if w.is_empty() => println!("warnings: none"),
            Some(w) => {
                for w in w {
                    println!("WARNING {}: {}", w.kind, w.detail);
                }
            }
            None => {}
        }
    }
    Ok(ExitCode::SUCCESS)
}

pub fn bench(a: &BenchArgs) -> anyhow::Result<ExitCode> {
    use crate::bench::{self, RoundTripMode, RoundTrips};
    if !(a.seconds.is_finite() && a.seconds > 0.0 && a.seconds <= 3600.0) {
        return Err(bad(format!(
            "--seconds: must be in (0, 3600], got {}",
            a.seconds
        )));
    }
    let knobs = hil_bus::rt::RtKnobs {
        rt_priority: a.rt_priority,
        cpus: if a.cpu.is_empty() {
            None
        } else {
            Some(a.cpu.clone())
        },
        mlockall: false,
        timer_slack_ns: if a.spin_us > 0 || a.rt_priority.is_some() {
            Some(1)
        } else {
            None
        },
        spin_us: a.spin_us,
    };
    knobs
        .validate()
        .map_err(|e| bad(format!("--{}", e.replace('_', "-"))))?;
    // The full rig, realtime, for `seconds` of the tip-in (event at 6 s),
    // then lockstep (event and spin waits): the same knobs as the floor, as
    // `[timing]`, so every loop gets the default layout derived from them
    // (rate-monotonic priorities, phases); `--set` changes the layout.
    let mut sets = vec![
        format!("drive.duration_s={}", a.seconds.max(1.0)),
        "timing.wake_log=true".to_string(),
    ];
    if let Some(p) = a.rt_priority {
        sets.push(format!("timing.rt_priority={p}"));
    }
    if a.spin_us > 0 {
        sets.push(format!("timing.spin_us={}", a.spin_us));
    }
    if let Some(s) = knobs.timer_slack_ns {
        sets.push(format!("timing.timer_slack_ns={s}"));
    }
    if !a.cpu.is_empty() {
        sets.push(format!(
            "timing.cpus=[{}]",
            a.cpu
                .iter()
                .map(|c| c.to_string())
                .collect::<Vec<_>>()
                .join(",")
        ));
    }
    sets.extend(a.sets.iter().cloned());
    // Bad input is rejected before anything is measured.
    let spec = crate::spec::RunSpec::resolve("tip-in", None, &sets)?;
    let mut spin_sets = sets.clone();
    spin_sets.push("timing.lockstep_wait=\"spin\"".into());
    let spin_spec = crate::spec::RunSpec::resolve("tip-in", None, &spin_sets)?;

    // The floor is measured under the same PM QoS as the rig's layout (held
    // for the whole bench; cyclictest gets the same value, or is told not to
    // tune the system when the layout does not).
    let dma_latency = spec.timing.cpu_dma_latency();
    let _dma_guard = match dma_latency.map(hil_bus::rt::request_cpu_dma_latency) {
        Some(Err(e)) => {
            eprintln!("warning: {e}");
            None
        }
        other => other.and_then(Result::ok),
    };
    let _load = (a.load > 0).then(|| bench::spawn_cpu_load(a.load));
    let exe = std::env::current_exe()?;
    let dir = match &a.out {
        Some(d) => d.clone(),
        None => std::path::PathBuf::from("runs").join(format!("bench-{}", crate::ui::timestamp())),
    };
    std::fs::create_dir_all(&dir)?;
    let progress = crate::ui::progress_bar(7, "bench");
    progress.set_message("bare loop");
    let bare = bench::bare_loop(a.seconds, &knobs);
    progress.inc(1);
    progress.set_message("cyclictest");
    let cyclictest = bench::cyclictest(
        "cyclictest",
        a.seconds,
        &knobs,
        dma_latency,
        &dir.join("cyclictest.json"),
    );
    progress.inc(1);
    progress.set_message("iceoryx2 round trip (event)");
    let instance = format!("bench{}", std::process::id());
    let rt_seconds = RoundTrips::Seconds(a.seconds.min(10.0));
    let event = bench::ipc_roundtrip_rt(rt_seconds, RoundTripMode::Event, &exe, &instance, &knobs)?;
    progress.inc(1);
    progress.set_message("iceoryx2 round trip (spin)");
    let spin = bench::ipc_roundtrip_rt(rt_seconds, RoundTripMode::Spin, &exe, &instance, &knobs)?;
    progress.inc(1);
    let mut report = bench::BenchReport::new(bare, Some(event), Some(spin));
    match cyclictest {
        Ok(Some(c)) => report.cyclictest = Some(c),
        Ok(None) => report.cyclictest_note = Some("not installed: Debian package rt-tests".into()),
        Err(e) => {
            report.cyclictest_note = Some(format!("failed: {}", crate::error::one_line_error(&e)))
        }
    }

    progress.set_message("full rig, realtime");
    let rt_opts = crate::orchestrate::RunOptions {
        quiet: true,
        ..crate::orchestrate::RunOptions::new(Mode::Realtime)
    };
    std::fs::create_dir_all(dir.join("realtime"))?;
    let rt = crate::orchestrate::run(&spec, &dir.join("realtime"), &rt_opts)?;
    rt.write(&dir.join("realtime").join("summary.json"))?;
    report.rig_realtime = Some(serde_json::to_value(&rt.timing)?);
    report.rig_realtime_rt = Some(rt.rt.clone());
    let mut logs = Vec::new();
    for p in ["plant", "actuator", "controller"] {
        let Some(doc) =
            std::fs::read_to_string(dir.join("realtime").join(format!("wake-{p}.json")))
                .ok()
                .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        else {
            continue;
        };
        let (Some(log), Some(period_ns)) = (
            doc.get("log")
                .and_then(|l| serde_json::from_value::<hil_bus::rt::WakeLog>(l.clone()).ok()),
            doc["period_ns"].as_u64(),
        ) else {
            continue;
        };
        report.histograms_us.insert(
            p.to_string(),
            bench::histogram_from_us(log.wake_late_us.iter().map(|&x| x as f64)),
        );
        logs.push((p, log, period_ns));
    }
    progress.inc(1);
    let lockstep = |spec: &crate::spec::RunSpec,
                    name: &str,
                    sets: &[String]|
     -> anyhow::Result<bench::LockstepBench> {
        let _ = sets; // already in `spec`
        let ls_opts = crate::orchestrate::RunOptions {
            mode: Mode::Lockstep,
            ..rt_opts.clone()
        };
        std::fs::create_dir_all(dir.join(name))?;
        let ls = crate::orchestrate::run(spec, &dir.join(name), &ls_opts)?;
        ls.write(&dir.join(name).join("summary.json"))?;
        let ticks = ls
            .timing
            .as_ref()
            .and_then(|t| t.plant.as_ref())
            .map_or(0, |p| p.cycles);
        Ok(bench::LockstepBench::new(
            ticks,
            ls.loop_wall_s.unwrap_or(ls.wall_s),
            report.ipc_roundtrip_us.event.as_ref(),
        )
        .with_spin(report.ipc_roundtrip_us.spin.as_ref()))
    };
    progress.set_message("full rig, lockstep (event)");
    let ls_event = lockstep(&spec, "lockstep", &sets)?;
    progress.inc(1);
    progress.set_message("full rig, lockstep (spin)");
    let ls_spin = lockstep(&spin_spec, "lockstep-spin", &spin_sets)?;
    report.rig_lockstep = Some(ls_event);
    report.rig_lockstep_spin = Some(ls_spin);
    progress.inc(1);
    progress.finish_and_clear();
    println!("{}", bench::render_table(&report));

    // Figures: histograms of every loop against the floor, and the timelines.
    let prio = a
        .rt_priority
        .map_or("SCHED_OTHER".to_string(), |p| format!("SCHED_FIFO {p}"));
    let load = if a.load > 0 {
        format!(", load {}", a.load)
    } else {
        String::new()
    };
    let dma = dma_latency.map_or(String::new(), |v| format!(", cpu_dma_latency {v} µs"));
    let what = format!("{prio}, spin {} µs{dma}{load}, {} s", a.spin_us, a.seconds);
    let mut hists: Vec<(String, &bench::HistogramUs)> =
        vec![("bare loop".into(), &report.bare_loop.histogram_us)];
    if let Some(c) = &report.cyclictest {
        hists.push(("cyclictest".into(), &c.histogram_us));
    }
    for (p, h) in &report.histograms_us {
        hists.push((format!("rig {p}"), h));
    }
    let hist_png = dir.join("latency-histogram.png");
    if let Err(e) = crate::bench_figures::plot_latency_histograms(
        &hist_png,
        &format!("wake-up lateness, {what}"),
        &hists,
    ) {
        eprintln!("warning: {hist_png:?}: {e:#}");
    }
    let mut panels: Vec<(String, &hil_bus::rt::WakeLog, u64)> = vec![(
        "bare loop".into(),
        &report.bare_loop.wake_log,
        bench::BARE_LOOP_PERIOD_NS,
    )];
    for (p, log, period) in &logs {
        panels.push((format!("rig {p}"), log, *period));
    }
    let timeline_png = dir.join("wake-timeline.png");
    if let Err(e) = crate::bench_figures::plot_wake_timelines(
        &timeline_png,
        &format!("wake-up lateness per cycle, {what}"),
        &panels,
    ) {
        eprintln!("warning: {timeline_png:?}: {e:#}");
    }
    let text = report.to_json()? + "\n";
    std::fs::write(dir.join("bench.json"), &text)?;
    if let Some(p) = &a.json {
        std::fs::write(p, &text).map_err(|e| bad(format!("--json {}: {e}", p.display())))?;
    }
    println!(
        "written to {} (bench.json, latency-histogram.png, wake-timeline.png)",
        dir.display()
    );
    Ok(ExitCode::SUCCESS)
}
