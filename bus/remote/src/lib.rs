//! hil-remote: the ECU's side of the bus carried to another host.
//!
//! On the rig host the 1 kHz plant ↔ actuator path stays on iceoryx2 shared
//! memory; what an ECU exchanges with the rig — `rig/control`,
//! `plant/sensors` and the lockstep tick events down, `controller/command`,
//! `controller/state`, `timing/report` and `lockstep/controller_done` up —
//! is bridged over one zenoh session (TCP) to the ECU host, whose own
//! iceoryx2 (its own root, its own shared memory) offers the same services,
//! so any ECU that attaches locally attaches there unchanged.
//!
//! - [`endpoint`]: `tcp/ADDR:PORT`; the rig never listens on every interface.
//! - [`zconfig`]: the zenoh session of each side (peer to peer, no discovery).
//! - [`hello`]: the handshake (session id and ABI version presented, the
//!   run handed over or the peer refused), the clock-offset estimate.
//! - [`wire`]: a batch of bus items in order; payloads as their own bytes.
//! - [`rig_side`]: `rig run --remote-listen` — serves the run, mirrors the
//!   remote ECU's ports on the rig's bus.
//! - [`ecu_side`]: `rig remote --connect` — presents the session, offers the
//!   services on the ECU host's bus, maps stamps onto the rig's clock.
//! - [`stats`]: what each side counted, so the two add up.
//! - [`rtprio`]: SCHED_FIFO for the bridge's path, between actuator and ECU.
//! - [`echo`]: the bridge's round trip for `rig bench --remote`.
//!
//! Timing: each direction is one thread that waits on its bus (a lockstep
//! event, or a short poll in realtime: iceoryx2 pub-sub has no wake-up of
//! its own) and one that blocks on zenoh. Nothing of this runs inside the
//! rig's real-time loops.

mod carry;
pub mod echo;
pub mod ecu_side;
pub mod endpoint;
pub mod hello;
mod poll;
pub mod rig_side;
pub mod rtprio;
pub mod stats;
pub mod wire;
pub mod zconfig;

pub use endpoint::Endpoint;

/// zenoh's version, as summary.json names the transport.
pub const TRANSPORT: &str = "zenoh 1.10.0";

/// Errors of setting up or running a bridge; each names what failed.
#[derive(Debug, thiserror::Error)]
pub enum RemoteError {
    #[error("{what}: {reason}")]
    Config { what: String, reason: String },
    #[error("{endpoint}: cannot open the zenoh session: {reason}")]
    Open { endpoint: String, reason: String },
    #[error("no rig answered at {endpoint} within {timeout_s} s (is `rig run … --remote-listen {endpoint}` running, and is that address reachable from this host?)")]
    NoRig { endpoint: String, timeout_s: f64 },
    #[error("the rig at {endpoint} refused this ECU host: {reason}")]
    Refused { endpoint: String, reason: String },
    #[error("the rig at {endpoint} answered with something this rig remote cannot read: {reason}")]
    BadAnswer { endpoint: String, reason: String },
    #[error("the rig at {endpoint} went away without ending the run (it gave up waiting for an ECU here, or it died)")]
    RigGone { endpoint: String },
    #[error("{0}")]
    Bus(#[from] hil_bus::services::BusError),
    #[error("zenoh: {0}")]
    Zenoh(String),
}

pub(crate) fn zerr(e: impl std::fmt::Display) -> RemoteError {
    RemoteError::Zenoh(e.to_string())
}
