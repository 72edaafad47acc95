//! `rig bench --remote tcp/ADDR:PORT`: the bridge's round trip, measured
//! through the bridge (`hil_remote::echo`) in the same run as the iceoryx2
//! round trips: the rig host publishes a sensor sample every millisecond on
//! its bus, the ECU host (`rig remote --connect … --echo`) answers each at
//! once, and the round trip is taken from the sample's stamp to the
//! answer's arrival on the rig host's bus.

use std::time::{Duration, Instant};

use hil_bus::services::{topic, Bus, TopicPublisher, TopicService, TopicSubscriber};
use hil_core::msg::{ClutchCommand, Percentiles, RigControl, Sensors, ABI_VERSION};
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
    let bridge = serve_echo(
        endpoint,
        &instance,
        session,
        poll,
        attach_timeout,
        rt_priority,
    )?;
    eprintln!(
        "rig bench: on the ECU host run: rig remote --connect {endpoint} --session {session} --out DIR --echo"
    );
    let bus = Bus::open(&instance, "bench-remote").map_err(|e| anyhow::anyhow!("{e}"))?;
    let ports = EchoPorts::open(&bus, session)?;
    let t0 = Instant::now();
    while !(bridge.attached() && ports.sensors_svc.dynamic_config().number_of_subscribers() > 0) {
        if t0.elapsed() > attach_timeout {
            anyhow::bail!(
                "--remote {endpoint}: no ECU host attached within {} s",
                attach_timeout.as_secs_f64()
            );
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    let (pings, mut rtts_ns) = ports.ping_every_tick(session, seconds);
    let _ = ports.control.send_copy(RigControl::new(session, 0, true));
    let report = bridge.finish(Duration::from_secs(3));
    rtts_ns.sort_unstable();
    Ok(RemoteRoundTrip {
        endpoint: endpoint.to_string(),
        pings,
        round_trips: rtts_ns.len() as u64,
        mean: if rtts_ns.is_empty() {
            0.0
        } else {
            rtts_ns.iter().sum::<u64>() as f64 * 1e-3 / rtts_ns.len() as f64
        },
        latency: sorted_percentiles_us(&rtts_ns),
        bridge: report,
    })
}

/// The rig side's bridge for an echo run on `instance`: a realtime
/// session whose "ECU" answers every plant tick.
fn serve_echo(
    endpoint: hil_remote::Endpoint,
    instance: &str,
    session: u64,
    poll: Duration,
    attach_timeout: Duration,
    rt_priority: Option<i32>,
) -> anyhow::Result<RigBridge> {
    RigBridge::serve(RigServe {
        endpoint,
        zenoh_config: None,
        instance: instance.to_string(),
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
    .map_err(|e| rig_run::error::bad(format!("--remote {endpoint}: {e}")))
}

/// The rig host's ports of the echo: the control (the session announced
/// as soon as it exists), the pings out, the answers back.
struct EchoPorts {
    control: TopicPublisher<RigControl>,
    sensors_svc: TopicService<Sensors>,
    sensors: TopicPublisher<Sensors>,
    commands: TopicSubscriber<ClutchCommand>,
}

impl EchoPorts {
    /// Opens them on `bus`, announcing `session` on the control at once.
    fn open(bus: &Bus, session: u64) -> anyhow::Result<Self> {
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
        Ok(EchoPorts {
            control,
            sensors_svc,
            sensors,
            commands,
        })
    }

    /// A ping every plant period for `seconds` (after a warm-up): the
    /// pings counted and the round trips [ns] of the answers in time.
    fn ping_every_tick(&self, session: u64, seconds: f64) -> (u64, Vec<u64>) {
        let period_ns = hil_bus::services::PLANT_PERIOD_NS;
        let start = hil_bus::rt::now_ns() + 10 * period_ns;
        let warmup = 200u64;
        let n = warmup + (seconds * 1e3).round() as u64;
        let mut rtts_ns: Vec<u64> = Vec::with_capacity(n as usize);
        for k in 0..n {
            hil_bus::rt::sleep_until_ns(start + k * period_ns);
            let _ = self.sensors.send_copy(hil_remote::echo::ping(session, k));
            // Answers arrive within the period or not at all (counted as missing).
            while hil_bus::rt::now_ns() < start + (k + 1) * period_ns - 50_000 {
                while let Ok(Some(c)) = self.commands.receive() {
                    let h = c.payload().header;
                    if h.session_id == session && h.tick >= warmup {
                        rtts_ns.push(hil_bus::rt::now_ns().saturating_sub(h.plant_stamp_ns));
                    }
                }
                std::thread::sleep(Duration::from_micros(5));
            }
        }
        (n - warmup, rtts_ns)
    }
}

/// min/p50/p99/p99.9/max [µs] of sorted round trips [ns] (0 of none).
fn sorted_percentiles_us(sorted_ns: &[u64]) -> Percentiles {
    let q = |p: f64| {
        sorted_ns
            .get(((sorted_ns.len().max(1) - 1) as f64 * p).round() as usize)
            .map_or(0.0, |&v| v as f64 * 1e-3)
    };
    Percentiles {
        min: q(0.0),
        p50: q(0.5),
        p99: q(0.99),
        p999: q(0.999),
        max: q(1.0),
    }
}
