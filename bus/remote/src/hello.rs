//! The handshake before any bus item crosses: the ECU host presents the
//! run's session id and its bus ABI version (a zenoh query on
//! [`HELLO_KEY`]); the rig answers with the run ([`Welcome`]) or refuses
//! (a zenoh error reply, the reason as text), and says so on its own side
//! too. Then the ECU host measures the clock offset on [`clock_key`]
//! (NTP's four-time-stamp rule on the fastest of several round trips) and
//! data flows on [`down_key`] / [`up_key`], which carry the session.

use serde::{Deserialize, Serialize};

use hil_core::msg::ABI_VERSION;

/// Where the rig answers hellos.
pub const HELLO_KEY: &str = "clutch-hil/hello";

/// The rig's clock, for the ECU host's offset estimate.
pub fn clock_key(session: u64) -> String {
    format!("clutch-hil/{session}/clock")
}
/// The rig's liveliness token: there while the rig serves the run.
pub fn rig_alive_key(session: u64) -> String {
    format!("clutch-hil/{session}/rig")
}
/// Rig → ECU host: sensors, control, lockstep ticks.
pub fn down_key(session: u64) -> String {
    format!("clutch-hil/{session}/down")
}
/// ECU host → rig: commands, controller state, timing reports, done events, attach, statistics.
pub fn up_key(session: u64) -> String {
    format!("clutch-hil/{session}/up")
}

/// What the ECU host presents.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Hello {
    pub abi_version: u32,
    pub session_id: u64,
    /// Who is asking (`rig remote <version> on <host>`), for the rig's log.
    pub peer: String,
}

impl Hello {
    pub fn new(session_id: u64, peer: String) -> Self {
        Hello {
            abi_version: ABI_VERSION,
            session_id,
            peer,
        }
    }
}

/// The rig's answer to a good hello: the run, as the ECU host needs it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Welcome {
    pub abi_version: u32,
    pub session_id: u64,
    /// `realtime` or `lockstep`.
    pub mode: String,
    /// The rig's run.json, verbatim (what the ECU calibrates from).
    pub run_json: String,
    /// The controller the scenario names (the run itself is `external`):
    /// what `rig remote --ecu` runs unless told otherwise.
    pub scenario_controller: String,
    pub plant_period_ns: u64,
    pub controller_period_ns: u64,
    pub connect_timeout_s: f64,
    /// SCHED_FIFO priority for the ECU host's bridge path (realtime runs
    /// whose loops run SCHED_FIFO; [`crate::rtprio`]), if any.
    #[serde(default)]
    pub bridge_rt_priority: Option<i32>,
}

/// Why the rig refused a hello, or `None`.
pub fn refusal(hello: &Hello, session: u64) -> Option<String> {
    if hello.abi_version != ABI_VERSION {
        return Some(format!(
            "bus ABI version {} refused: this rig speaks ABI version {ABI_VERSION}",
            hello.abi_version
        ));
    }
    if hello.session_id != session {
        return Some(format!(
            "session {} refused: not this run's session (the rig prints it, and its connect.json holds it)",
            hello.session_id
        ));
    }
    None
}

/// ECU host → rig, once the ECU's ports are on the ECU host's bus (and again
/// when they change): which lockstep tick events it listens on, so the rig
/// side opens the same ports on the rig's bus, no more.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Attach {
    pub plant_tick_listeners: usize,
    pub controller_tick_listeners: usize,
    /// How many times the ECU host's bridge started (1, 2 after a restart, ...).
    pub bridge_life: u32,
    /// This bridge process's own id (changes with every start, whatever `bridge_life` says).
    #[serde(default)]
    pub bridge_id: u64,
}

/// A clock offset estimate: `local − rig` [ns] and the round trip it came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct ClockOffset {
    pub offset_ns: i64,
    /// Round trip of the exchange used [ns]: the offset is within half of it.
    pub rtt_ns: u64,
}

/// NTP's offset from one exchange: sent at `t0` (local), answered at `t1`
/// (rig), received at `t2` (local): `local − rig = (t0 + t2)/2 − t1`.
pub fn offset_of(t0: u64, t1: u64, t2: u64) -> ClockOffset {
    let mid = t0 / 2 + t2 / 2 + (t0 % 2 + t2 % 2) / 2;
    ClockOffset {
        offset_ns: mid as i64 - t1 as i64,
        rtt_ns: t2.saturating_sub(t0),
    }
}

/// The estimate of the fastest exchange (the least room for asymmetry).
pub fn best(samples: &[ClockOffset]) -> Option<ClockOffset> {
    samples.iter().copied().min_by_key(|s| s.rtt_ns)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_rig_refuses_another_abi_or_session_and_says_which() {
        let ok = Hello::new(42, "test".into());
        assert_eq!(refusal(&ok, 42), None);
        let wrong = Hello::new(41, "test".into());
        assert!(refusal(&wrong, 42)
            .unwrap()
            .starts_with("session 41 refused"));
        let mut old = Hello::new(42, "test".into());
        old.abi_version = ABI_VERSION + 1;
        assert!(refusal(&old, 42)
            .unwrap()
            .contains(&format!("this rig speaks ABI version {ABI_VERSION}")));
    }

    #[test]
    fn the_offset_is_the_midpoint_rule_on_the_fastest_exchange() {
        // Local clock 1000 ns ahead, 100 ns each way.
        let o = offset_of(10_000, 9_100, 10_200);
        assert_eq!(
            o,
            ClockOffset {
                offset_ns: 1_000,
                rtt_ns: 200
            }
        );
        let slow = offset_of(0, 0, 5_000);
        assert_eq!(best(&[slow, o]), Some(o));
        assert_eq!(best(&[]), None);
        // Asymmetry shows as error of at most half the round trip.
        let asym = offset_of(10_000, 9_190, 10_200);
        assert!((asym.offset_ns - 1_000).unsigned_abs() <= asym.rtt_ns / 2);
    }

    #[test]
    fn keys_carry_the_session() {
        assert_eq!(down_key(5), "clutch-hil/5/down");
        assert_eq!(up_key(5), "clutch-hil/5/up");
        assert_eq!(clock_key(5), "clutch-hil/5/clock");
    }
}
