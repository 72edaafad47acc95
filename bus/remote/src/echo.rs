//! The bridge's round trip, measured through the bridge itself (`rig bench
//! --remote`): the rig host publishes a sensor sample every millisecond,
//! the ECU host's `rig remote --echo` answers each with a command carrying
//! the sample's stamp as soon as it sees it, and the rig host takes the
//! round trip from that stamp (moved back onto its clock exactly) to the
//! command's arrival on its bus. Both bridges' polls, zenoh and the network
//! are in it; an ECU's own compute time is not.

use std::time::{Duration, Instant};

use hil_bus::services::{topic, Bus};
use hil_core::msg::{ClutchCommand, Consumed, Sensors};

use crate::RemoteError;

/// The ECU host's echo: every sensor sample answered at once, until the
/// rig sends stop or `deadline` passes. Returns the samples answered.
pub fn echo(
    instance: &str,
    session: u64,
    poll: Duration,
    deadline: Instant,
) -> Result<u64, RemoteError> {
    let bus = Bus::open(instance, "remote-echo")?;
    let sensors = bus.subscriber::<topic::PlantSensors>()?;
    let control = bus.subscriber::<topic::RigControl>()?;
    let command = bus.publisher::<topic::ControllerCommand>()?;
    let mut answered = 0u64;
    loop {
        while let Ok(Some(c)) = control.receive() {
            if c.payload().stop == 1 && c.payload().session_id == session {
                return Ok(answered);
            }
        }
        while let Ok(Some(s)) = sensors.receive() {
            let s: Sensors = *s.payload();
            let mut header = s.header;
            header.sent_ns = hil_bus::rt::now_ns();
            let c = ClutchCommand {
                header,
                clamp_force_cmd_n: 4000.0,
                engine_torque_limit_nm: 0.0,
                engine_limit_active: 0,
                _pad: 0,
                sensors_used: Consumed::of(&s.header),
            };
            if command.send_copy(c).is_ok() {
                answered += 1;
            }
        }
        if Instant::now() > deadline || hil_bus::shutdown::requested() {
            return Ok(answered);
        }
        hil_bus::rt::sleep_until_ns(hil_bus::rt::now_ns() + poll.as_nanos() as u64);
    }
}

/// One sensor sample of the echo's ping (tick `k`, stamped now).
pub fn ping(session: u64, k: u64) -> Sensors {
    let now = hil_bus::rt::now_ns();
    let mut s = Sensors::default();
    s.header.session_id = session;
    s.header.seq = k as u32;
    s.header.tick = k;
    s.header.sim_time_ns = k * 1_000_000;
    s.header.plant_stamp_ns = now;
    s.header.sent_ns = now;
    s.gear = 2;
    s
}
