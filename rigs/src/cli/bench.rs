//! `rig bench`: the floor (bare loop, cyclictest), the iceoryx2 round trip
//! and the full rig (realtime, lockstep) in one run, with ratios and figures.

use std::process::ExitCode;

use super::BenchArgs;
use rig_run::error::bad;
use rig_run::spec::Mode;

/// A loop's wake-up log from the rig's realtime run: (process, log, period [ns]).
type RigWakeLog = (&'static str, hil_bus::rt::WakeLog, u64);

pub fn bench(a: BenchArgs) -> anyhow::Result<ExitCode> {
    // Bad input is rejected before anything is measured.
    if !(a.seconds.is_finite() && a.seconds > 0.0 && a.seconds <= 3600.0) {
        return Err(bad(format!(
            "--seconds: must be in (0, 3600], got {}",
            a.seconds
        )));
    }
    let mut knobs = knobs_of(&a)?;
    if a.floor_only {
        return floor_only(&a, &knobs);
    }
    let remote = remote_endpoint(&a)?;
    let sets = rig_sets(&a, &knobs);
    let mut spec = rig_run::expect::resolve("tip-in", None, &sets)?;
    // The realtime rig where `rig run` would put it (`placement =
    // "quiet-cpu"` via --set), the floor (and the round trips) on the
    // loops' CPU then.
    if a.cpu.is_empty() {
        let (interrupts, allowed) = rig_run::cpu_placement::probe();
        if let Some(p) = rig_run::cpu_placement::apply(&mut spec.timing, &interrupts, &allowed) {
            println!("{}", p.because);
            knobs.cpus = Some(p.loops);
        }
    }
    let mut spin_sets = sets.clone();
    spin_sets.push("timing.lockstep_wait=\"spin\"".into());
    let spin_spec = rig_run::expect::resolve("tip-in", None, &spin_sets)?;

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
    let _load = (a.load > 0).then(|| rig_tools::bench::spawn_cpu_load(a.load));
    let dir = match &a.out {
        Some(d) => d.clone(),
        None => {
            std::path::PathBuf::from("runs").join(format!("bench-{}", rig_run::ui::timestamp()))
        }
    };
    std::fs::create_dir_all(&dir)?;
    let progress = rig_run::ui::progress_bar(7, "bench");
    let mut report = measure_floor(&a, &knobs, remote, dma_latency, &dir, &progress)?;
    let logs = measure_rig(&mut report, &spec, &spin_spec, &knobs, &dir, &progress)?;
    progress.finish_and_clear();
    println!("{}", rig_tools::bench::render_table(&report));
    for w in rig_run::host_noise::warnings(std::path::Path::new("/sys")) {
        println!("warning: {w}");
    }
    write_figures(&a, &report, &logs, dma_latency, &dir);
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

/// `--floor-only`: the bare loop alone, its result as JSON (the
/// histogram included; every cycle's lateness is not kept).
fn floor_only(a: &BenchArgs, knobs: &hil_bus::rt::RtKnobs) -> anyhow::Result<ExitCode> {
    let path = match (&a.json, &a.out) {
        (Some(p), _) => p.clone(),
        (None, Some(d)) => d.join("floor.json"),
        (None, None) => std::path::PathBuf::from("runs")
            .join(format!("floor-{}", rig_run::ui::timestamp()))
            .join("floor.json"),
    };
    if let Some(d) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(d).map_err(|e| bad(format!("--out {}: {e}", d.display())))?;
    }
    let bare = rig_tools::bench::bare_loop(a.seconds, knobs);
    let w = &bare.wake_late_us;
    println!(
        "bare loop: {} cycles, {} misses (longest run {}), wake-up lateness p99 {:.1} µs, p99.9 {:.1} µs, max {:.1} µs; CPUs {:?}",
        bare.cycles, bare.deadline_misses, bare.max_consecutive_misses, w.p99, w.p999, w.max, bare.rt.cpus
    );
    std::fs::write(&path, serde_json::to_string_pretty(&bare)? + "\n")?;
    println!("written to {}", path.display());
    Ok(ExitCode::SUCCESS)
}

/// The floor's RT knobs from the flags, checked.
fn knobs_of(a: &BenchArgs) -> anyhow::Result<hil_bus::rt::RtKnobs> {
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
        .map_err(|e| bad(format!("--{}: {}", e.key.replace('_', "-"), e.reason)))?;
    Ok(knobs)
}

/// `--remote`, checked with `--remote-timeout`.
fn remote_endpoint(a: &BenchArgs) -> anyhow::Result<Option<hil_remote::Endpoint>> {
    let remote = a
        .remote
        .as_deref()
        .map(|ep| {
            let e: hil_remote::Endpoint = ep.parse().map_err(|e| bad(format!("--remote {e}")))?;
            e.check_listen().map_err(|e| bad(format!("--remote {e}")))?;
            Ok::<_, anyhow::Error>(e)
        })
        .transpose()?;
    if !(a.remote_timeout.is_finite() && a.remote_timeout > 0.0) {
        return Err(bad(format!(
            "--remote-timeout: must be a finite number of seconds > 0, got {}",
            a.remote_timeout
        )));
    }
    Ok(remote)
}

/// The full rig's `--set`s: `seconds` of the tip-in (event at 6 s) with the
/// same knobs as the floor, as `[timing]`, so every loop gets the default
/// layout derived from them (rate-monotonic priorities, phases); the user's
/// `--set`s last (they change the layout).
fn rig_sets(a: &BenchArgs, knobs: &hil_bus::rt::RtKnobs) -> Vec<String> {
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
    sets
}

/// What the host gives without the rig: the bare loop, cyclictest, the
/// iceoryx2 round trips and, with `--remote`, the bridge's.
fn measure_floor(
    a: &BenchArgs,
    knobs: &hil_bus::rt::RtKnobs,
    remote: Option<hil_remote::Endpoint>,
    dma_latency: Option<i32>,
    dir: &std::path::Path,
    progress: &indicatif::ProgressBar,
) -> anyhow::Result<rig_tools::bench::BenchReport> {
    use rig_tools::bench::{self, RoundTripMode, RoundTrips};
    let exe = std::env::current_exe()?;
    progress.set_message("bare loop");
    let bare = bench::bare_loop(a.seconds, knobs);
    progress.inc(1);
    progress.set_message("cyclictest");
    let cyclictest = bench::cyclictest(
        "cyclictest",
        a.seconds,
        knobs,
        dma_latency,
        &dir.join("cyclictest.json"),
    );
    progress.inc(1);
    progress.set_message("iceoryx2 round trip (event)");
    let instance = format!("bench{}", std::process::id());
    let rt_seconds = RoundTrips::Seconds(a.seconds.min(10.0));
    let event = bench::ipc_roundtrip_rt(rt_seconds, RoundTripMode::Event, &exe, &instance, knobs)?;
    progress.inc(1);
    progress.set_message("iceoryx2 round trip (spin)");
    let spin = bench::ipc_roundtrip_rt(rt_seconds, RoundTripMode::Spin, &exe, &instance, knobs)?;
    progress.inc(1);
    let mut report = bench::BenchReport::new(bare, Some(event), Some(spin));
    if let Some(ep) = remote {
        progress.set_message("bridge round trip (network)");
        report.remote_roundtrip_us = Some(bench::remote::remote_roundtrip(
            ep,
            a.seconds.min(10.0),
            std::time::Duration::from_micros(20),
            std::time::Duration::from_secs_f64(a.remote_timeout),
            a.rt_priority.map(hil_remote::rtprio::bridge_priority),
        )?);
    }
    match cyclictest {
        Ok(Some(c)) => report.cyclictest = Some(c),
        Ok(None) => report.cyclictest_note = Some("not installed: Debian package rt-tests".into()),
        Err(e) => {
            report.cyclictest_note = Some(format!("failed: {}", rig_run::error::one_line_error(&e)))
        }
    }
    Ok(report)
}

/// The full rig: realtime (its timing, RT block and every loop's wake-up
/// log into `report`), then lockstep with event and spin waits.
fn measure_rig(
    report: &mut rig_tools::bench::BenchReport,
    spec: &rig_run::spec::RunSpec,
    spin_spec: &rig_run::spec::RunSpec,
    knobs: &hil_bus::rt::RtKnobs,
    dir: &std::path::Path,
    progress: &indicatif::ProgressBar,
) -> anyhow::Result<Vec<RigWakeLog>> {
    progress.set_message("full rig, realtime");
    // The floor measures the run's own seconds: from its start, for its
    // duration.
    let window = rig_tools::bench::BesideWindow {
        start_ns: std::sync::Arc::new(std::sync::atomic::AtomicU64::new(0)),
        span_ns: (spec.drive.duration_s * 1e9).round() as u64,
    };
    let rt_opts = rig_run::orchestrate::RunOptions {
        quiet: true,
        start_notice: Some(window.start_ns.clone()),
        ..rig_run::orchestrate::RunOptions::new(Mode::Realtime)
    };
    std::fs::create_dir_all(dir.join("realtime"))?;
    // The floor of the same seconds: a bare loop on each CPU the loops may
    // run on (pinned to it), one priority above the plant, for as long as
    // the rig runs.
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let mut beside = Vec::new();
    if let Some(p) = knobs.rt_priority {
        let cpus = knobs.cpus.clone().unwrap_or_else(hil_bus::rt::current_cpus);
        for cpu in cpus {
            let beside_knobs = hil_bus::rt::RtKnobs {
                rt_priority: Some((p + 1).min(99)),
                cpus: Some(vec![cpu]),
                ..knobs.clone()
            };
            let max_s = spec.drive.duration_s + 60.0;
            beside.push(rig_tools::bench::bare_loop_beside(
                max_s,
                &beside_knobs,
                stop.clone(),
                Some(window.clone()),
            )?);
        }
    }
    let rt = rig_run::orchestrate::run(spec, &dir.join("realtime"), &rt_opts);
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    for h in beside {
        report.bare_loop_beside.push(
            h.join()
                .unwrap_or_else(|panic| std::panic::resume_unwind(panic)),
        );
    }
    let rt = rt?;
    rt.write(&dir.join("realtime").join("summary.json"))?;
    report.rig_realtime = Some(serde_json::to_value(&rt.timing)?);
    report.rig_realtime_rt = Some(serde_json::to_value(&rt.rt)?);
    let logs = wake_logs(&dir.join("realtime"));
    for (p, log, _) in &logs {
        report.histograms_us.insert(
            p.to_string(),
            rig_tools::bench::histogram_from_us(log.wake_late_us.iter().map(|&x| x as f64)),
        );
    }
    progress.inc(1);
    let lockstep = |spec: &rig_run::spec::RunSpec,
                    name: &str|
     -> anyhow::Result<rig_tools::bench::LockstepBench> {
        let ls_opts = rig_run::orchestrate::RunOptions {
            mode: Mode::Lockstep,
            start_notice: None,
            ..rt_opts.clone()
        };
        std::fs::create_dir_all(dir.join(name))?;
        let ls = rig_run::orchestrate::run(spec, &dir.join(name), &ls_opts)?;
        ls.write(&dir.join(name).join("summary.json"))?;
        let ticks = ls
            .timing
            .as_ref()
            .and_then(|t| t.plant.as_ref())
            .map_or(0, |p| p.cycles);
        Ok(rig_tools::bench::LockstepBench::new(
            ticks,
            ls.loop_wall_s.unwrap_or(ls.wall_s),
            report.ipc_roundtrip_us.event.as_ref(),
        )
        .with_spin(report.ipc_roundtrip_us.spin.as_ref()))
    };
    progress.set_message("full rig, lockstep (event)");
    let ls_event = lockstep(spec, "lockstep")?;
    progress.inc(1);
    progress.set_message("full rig, lockstep (spin)");
    let ls_spin = lockstep(spin_spec, "lockstep-spin")?;
    report.rig_lockstep = Some(ls_event);
    report.rig_lockstep_spin = Some(ls_spin);
    progress.inc(1);
    Ok(logs)
}

/// Every loop's wake-up log of a realtime run folder (`wake-<p>.json`); an
/// unreadable one is a warning naming it.
fn wake_logs(run_dir: &std::path::Path) -> Vec<RigWakeLog> {
    let mut logs = Vec::new();
    for p in hil_core::tasks::names() {
        match hil_bus::runner::WakeLogFile::read(run_dir, p) {
            Ok(Some(f)) => logs.push((p, f.log, f.period_ns)),
            Ok(None) => {}
            Err(e) => eprintln!("warning: {e}"),
        }
    }
    logs
}

/// Histograms of every loop against the floor, and the per-cycle timelines
/// (a figure that cannot be drawn is a warning).
fn write_figures(
    a: &BenchArgs,
    report: &rig_tools::bench::BenchReport,
    logs: &[RigWakeLog],
    dma_latency: Option<i32>,
    dir: &std::path::Path,
) {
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
    let mut hists: Vec<(String, &rig_tools::bench::HistogramUs)> =
        vec![("bare loop".into(), &report.bare_loop.histogram_us)];
    if let Some(c) = &report.cyclictest {
        hists.push(("cyclictest".into(), &c.histogram_us));
    }
    let beside: Vec<String> = report
        .bare_loop_beside
        .iter()
        .map(|b| {
            format!(
                "bare loop beside the rig, {}",
                rig_tools::bench::beside_label(b)
            )
        })
        .collect();
    for (b, label) in report.bare_loop_beside.iter().zip(&beside) {
        hists.push((label.clone(), &b.histogram_us));
    }
    for (p, h) in &report.histograms_us {
        hists.push((format!("rig {p}"), h));
    }
    let hist_png = dir.join("latency-histogram.png");
    if let Err(e) = rig_tools::bench_figures::plot_latency_histograms(
        &hist_png,
        &format!("wake-up lateness, {what}"),
        &hists,
    ) {
        eprintln!("warning: {hist_png:?}: {e:#}");
    }
    let mut panels: Vec<(String, &hil_bus::rt::WakeLog, u64)> = vec![(
        "bare loop".into(),
        &report.bare_loop.wake_log,
        rig_tools::bench::BARE_LOOP_PERIOD_NS,
    )];
    for (b, label) in report.bare_loop_beside.iter().zip(&beside) {
        panels.push((
            label.clone(),
            &b.wake_log,
            rig_tools::bench::BARE_LOOP_PERIOD_NS,
        ));
    }
    for (p, log, period) in logs {
        panels.push((format!("rig {p}"), log, *period));
    }
    let timeline_png = dir.join("wake-timeline.png");
    if let Err(e) = rig_tools::bench_figures::plot_wake_timelines(
        &timeline_png,
        &format!("wake-up lateness per cycle, {what}"),
        &panels,
    ) {
        eprintln!("warning: {timeline_png:?}: {e:#}");
    }
}
