//! `rig bench --remote tcp/ADDR:PORT`: the bridge's round trip, measured
//! through the bridge (`hil_remote::echo`) in the same run as the iceoryx2
//! round trips: the rig host publishes a sensor sample every millisecond on
//! its bus, the ECU host (`rig remote --connect … --echo`) answers each at
//! once, and the round trip is taken from the sample's stamp to the
//! answer's arrival on the rig host's bus.

use std::time::{Duration, Instant};

use hil_bus::services::{topic, Bus};
use hil_core::msg::{Percentiles, RigControl, ABI_VERSION};
use hil_remote::hello::Welcome;
use hil_remote::rig_side::{RemoteReport, RigBridge, RigServe};
use iceoryx2::service::port_factory::PortFactory as _;
use serde::{Deserialize, Serialize};

/// The bridge's round trip [µs] and what both bridges counted.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RemoteRoundTrip {
    pub endpoint: String,
    /// Pings sent (one per millisecond) and answers received in time.
    pub pings: u64,
    pub round_trips: u64,
    pub mean: f64,
    #[serde(flatten)]
    pub latency: Percentiles,
    /// Both sides' counts and CPU (`remote` of a run's summary.json).
    pub bridge: RemoteReport,
}

/// Serves on `endpoint`, waits up to `attach_timeout` for an ECU host's
/// `rig remote --echo`, then pings for `seconds`.
pub fn remote_roundtrip(
    endpoint: hil_remote::Endpoint,
    seconds: f64,
    poll: Duration,
    attach_timeout: Duration,
    rt_priority: Option<i32>,
) -> anyhow::Result<RemoteRoundTrip> {
    let instance = format!("benchr{}", std::process::id());
    let cfg = hil_bus::services::instance_config(&instance).map_err(|e| anyhow::anyhow!("{e}"))?;
    let _ = hil_bus::services::cleanup_stale(&cfg);
    let session = rig_run::orchestrate::new_session_id();
    let bridge = RigBridge::serve(RigServe {
        endpoint,
        zenoh_config: None,
        instance: instance.clone(),
        session,
        lockstep: false,
        welcome: Welcome {
            abi_version: ABI_VERSION,
            session_id: session,
            mode: "echo".into(),
            run_json: "{}".into(),
            scenario_controller: String::new(),
            plant_period_ns: hil_bus::services::PLANT_PERIOD_NS,
            // The echo answers every plant tick.
            controller_period_ns: hil_bus::services::PLANT_PERIOD_NS,
            connect_timeout_s: attach_timeout.as_secs_f64(),
            bridge_rt_priority: rt_priority,
        },
        poll,
        rt_priority,
    })
    .map_err(|e| rig_run::error::bad(format!("--remote {endpoint}: {e}")))?;
    eprintln!(
        "rig bench: on the ECU host run: rig remote --connect {endpoint} --session {session} --out DIR --echo"
    );
    let bus = Bus::open(&instance, "bench-remote").map_err(|e| anyhow::anyhow!("{e}"))?;
    let control = bus
        .publisher::<topic::RigControl>()
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let _ = control.send_copy(RigControl::new(session, 0, false));
    let sensors_svc = bus
        .topic::<topic::PlantSensors>()
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let sensors = bus
        .publisher::<topic::PlantSensors>()
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let commands = bus
        .subscriber::<topic::ControllerCommand>()
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let t0 = Instant::now();
    while !(bridge.attached() && sensors_svc.dynamic_config().number_of_subscribers() > 0) {
        if t0.elapsed() > attach_timeout {
            anyhow::bail!(
                "--remote {endpoint}: no ECU host attached within {} s",
                attach_timeout.as_secs_f64()
            );
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    let period_ns = hil_bus::services::PLANT_PERIOD_NS;
    let start = hil_bus::rt::now_ns() + 10 * period_ns;
    let warmup = 200u64;
    let n = warmup + (seconds * 1e3).round() as u64;
    let mut rtts_ns: Vec<u64> = Vec::with_capacity(n as usize);
    for k in 0..n {
        hil_bus::rt::sleep_until_ns(start + k * period_ns);
        let _ = sensors.send_copy(hil_remote::echo::ping(session, k));
        // Answers arrive within the period or not at all (counted as missing).
        while hil_bus::rt::now_ns() < start + (k + 1) * period_ns - 50_000 {
            while let Ok(Some(c)) = commands.receive() {
                let h = c.payload().header;
                if h.session_id == session && h.tick >= warmup {
                    rtts_ns.push(hil_bus::rt::now_ns().saturating_sub(h.plant_stamp_ns));
                }
            }
            std::thread::sleep(Duration::from_micros(5));
        }
    }
    let _ = control.send_copy(RigControl::new(session, 0, true));
    let report = bridge.finish(Duration::from_secs(3));
    rtts_ns.sort_unstable();
    let q = |p: f64| {
        rtts_ns
            .get(((rtts_ns.len().max(1) - 1) as f64 * p).round() as usize)
            .map_or(0.0, |&v| v as f64 * 1e-3)
    };
    Ok(RemoteRoundTrip {
        endpoint: endpoint.to_string(),
        pings: n - warmup,
        round_trips: rtts_ns.len() as u64,
        mean: if rtts_ns.is_empty() {
            0.0
        } else {
            rtts_ns.iter().sum::<u64>() as f64 * 1e-3 / rtts_ns.len() as f64
        },
        latency: Percentiles {
            min: q(0.0),
            p50: q(0.5),
            p99: q(0.99),
            p999: q(0.999),
            max: q(1.0),
        },
        bridge: report,
    })
}
