//! What one zenoh message between the two bridges holds: a batch of bus
//! items in the order they happened on the sending host. Samples are the
//! bus payloads' own bytes (`#[repr(C)]`, `bytemuck::Pod`: no padding, the
//! same layout on both x86_64/aarch64 little-endian hosts), events are their
//! id, and the two bridge messages (attach, statistics) are JSON. One
//! publisher per direction over one TCP connection keeps the order, so a
//! sample always arrives before the event that announces it.
//!
//! ```text
//! batch = "CHB1" | abi_version u32 | session u64 | items…
//! item  = kind u8 | len u16 | len bytes
//! ```
//! Integers little-endian. A batch of another ABI version or session is
//! dropped whole and counted ([`Refused`]).

use bytemuck::Pod;
use hil_core::msg::{
    ClutchCommand, ControllerState, Header, RigControl, Sensors, TimingReport, ABI_VERSION,
};

pub const MAGIC: [u8; 4] = *b"CHB1";
const HEADER_LEN: usize = 16;

/// The lockstep events that cross the link (`hil_bus::services::events`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Event {
    /// `lockstep/plant_tick`, rig → ECU.
    PlantTick,
    /// `lockstep/controller_tick`, rig → ECU.
    ControllerTick,
    /// `lockstep/controller_done`, ECU → rig.
    ControllerDone,
}

impl Event {
    pub const ALL: [Event; 3] = [
        Event::PlantTick,
        Event::ControllerTick,
        Event::ControllerDone,
    ];
    pub fn spec(self) -> hil_bus::services::EventSpec {
        use hil_bus::services::events;
        match self {
            Event::PlantTick => events::PLANT_TICK,
            Event::ControllerTick => events::CONTROLLER_TICK,
            Event::ControllerDone => events::CONTROLLER_DONE,
        }
    }
    fn code(self) -> u8 {
        match self {
            Event::PlantTick => 0,
            Event::ControllerTick => 1,
            Event::ControllerDone => 2,
        }
    }
    fn from_code(c: u8) -> Option<Event> {
        Event::ALL.into_iter().find(|e| e.code() == c)
    }
}

/// One item of a batch.
#[derive(Debug, Clone, PartialEq)]
pub enum Item {
    Control(RigControl),
    Sensors(Sensors),
    Command(ClutchCommand),
    ControllerState(ControllerState),
    TimingReport(TimingReport),
    /// A lockstep notification with its event id.
    Event(Event, u16),
    /// ECU → rig: the ECU's ports are there (JSON of [`crate::hello::Attach`]).
    Attach(Vec<u8>),
    /// ECU → rig at the end: the ECU side's counts (JSON of [`crate::stats::SideStats`]).
    Stats(Vec<u8>),
}

const K_CONTROL: u8 = 1;
const K_SENSORS: u8 = 2;
const K_COMMAND: u8 = 3;
const K_CONTROLLER_STATE: u8 = 4;
const K_TIMING_REPORT: u8 = 5;
const K_EVENT: u8 = 6;
const K_ATTACH: u8 = 7;
const K_STATS: u8 = 8;

/// Why a received batch was dropped.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum Refused {
    #[error("not a clutch-hil bridge batch")]
    NotABatch,
    #[error("bus ABI version {got}, this rig speaks {ABI_VERSION}")]
    AbiVersion { got: u32 },
    #[error("session {got} is not this run's")]
    WrongSession { got: u64 },
    #[error("item {index}: {reason}")]
    BadItem { index: usize, reason: &'static str },
}

/// Builds one batch in a reused buffer.
#[derive(Debug)]
pub struct BatchWriter {
    buf: Vec<u8>,
    items: usize,
}

impl BatchWriter {
    pub fn new(session: u64) -> Self {
        Self::with_abi(session, ABI_VERSION)
    }
    /// A writer that presents another ABI version (tests of the refusal).
    pub fn with_abi(session: u64, abi: u32) -> Self {
        let mut buf = Vec::with_capacity(4096);
        buf.extend_from_slice(&MAGIC);
        buf.extend_from_slice(&abi.to_le_bytes());
        buf.extend_from_slice(&session.to_le_bytes());
        BatchWriter { buf, items: 0 }
    }
    /// Empties the batch (keeps its header and capacity).
    pub fn clear(&mut self) {
        self.buf.truncate(HEADER_LEN);
        self.items = 0;
    }
    pub fn is_empty(&self) -> bool {
        self.items == 0
    }
    pub fn len(&self) -> usize {
        self.items
    }
    pub fn bytes(&self) -> &[u8] {
        &self.buf
    }
    fn raw(&mut self, kind: u8, bytes: &[u8]) {
        let len = u16::try_from(bytes.len()).expect("bus items are < 64 KiB");
        self.buf.push(kind);
        self.buf.extend_from_slice(&len.to_le_bytes());
        self.buf.extend_from_slice(bytes);
        self.items += 1;
    }
    fn pod<T: Pod>(&mut self, kind: u8, v: &T) {
        self.raw(kind, bytemuck::bytes_of(v));
    }
    pub fn push(&mut self, item: &Item) {
        match item {
            Item::Control(v) => self.pod(K_CONTROL, v),
            Item::Sensors(v) => self.pod(K_SENSORS, v),
            Item::Command(v) => self.pod(K_COMMAND, v),
            Item::ControllerState(v) => self.pod(K_CONTROLLER_STATE, v),
            Item::TimingReport(v) => self.pod(K_TIMING_REPORT, v),
            Item::Event(e, id) => {
                let mut b = [0u8; 3];
                b[0] = e.code();
                b[1..].copy_from_slice(&id.to_le_bytes());
                self.raw(K_EVENT, &b);
            }
            Item::Attach(json) => self.raw(K_ATTACH, json),
            Item::Stats(json) => self.raw(K_STATS, json),
        }
    }
}

fn read_pod<T: Pod>(b: &[u8], index: usize) -> Result<T, Refused> {
    bytemuck::try_pod_read_unaligned(b).map_err(|_| Refused::BadItem {
        index,
        reason: "wrong size for its kind",
    })
}

/// Decodes a batch of this session and ABI version, item by item in order.
pub fn decode(bytes: &[u8], session: u64, mut each: impl FnMut(Item)) -> Result<usize, Refused> {
    if bytes.len() < HEADER_LEN || bytes[..4] != MAGIC {
        return Err(Refused::NotABatch);
    }
    let abi = u32::from_le_bytes(bytes[4..8].try_into().expect("4 bytes"));
    if abi != ABI_VERSION {
        return Err(Refused::AbiVersion { got: abi });
    }
    let got = u64::from_le_bytes(bytes[8..16].try_into().expect("8 bytes"));
    if got != session {
        return Err(Refused::WrongSession { got });
    }
    // Checked whole before anything is handed on: a damaged batch is
    // dropped whole, never half-delivered.
    let mut items = Vec::new();
    let mut rest = &bytes[HEADER_LEN..];
    while !rest.is_empty() {
        let index = items.len();
        if rest.len() < 3 {
            return Err(Refused::BadItem {
                index,
                reason: "truncated",
            });
        }
        let kind = rest[0];
        let len = u16::from_le_bytes([rest[1], rest[2]]) as usize;
        let Some(body) = rest.get(3..3 + len) else {
            return Err(Refused::BadItem {
                index,
                reason: "truncated",
            });
        };
        let item = match kind {
            K_CONTROL => Item::Control(read_pod(body, index)?),
            K_SENSORS => Item::Sensors(read_pod(body, index)?),
            K_COMMAND => Item::Command(read_pod(body, index)?),
            K_CONTROLLER_STATE => Item::ControllerState(read_pod(body, index)?),
            K_TIMING_REPORT => Item::TimingReport(read_pod(body, index)?),
            K_EVENT if len == 3 => Item::Event(
                Event::from_code(body[0]).ok_or(Refused::BadItem {
                    index,
                    reason: "unknown event",
                })?,
                u16::from_le_bytes([body[1], body[2]]),
            ),
            K_ATTACH => Item::Attach(body.to_vec()),
            K_STATS => Item::Stats(body.to_vec()),
            _ => {
                return Err(Refused::BadItem {
                    index,
                    reason: "unknown kind",
                })
            }
        };
        items.push(item);
        rest = &rest[3 + len..];
    }
    let n = items.len();
    items.into_iter().for_each(&mut each);
    Ok(n)
}

/// Moves a CLOCK_MONOTONIC stamp by `offset_ns` (0, "not stamped", stays 0).
#[inline]
pub fn shift(stamp_ns: u64, offset_ns: i64) -> u64 {
    if stamp_ns == 0 {
        0
    } else {
        stamp_ns.wrapping_add_signed(offset_ns)
    }
}

/// Moves every clock stamp of an item from one host's clock to the other's:
/// the ECU host adds `local − rig` to what comes down and subtracts it from
/// what goes up, so the rig sees every stamp on its own clock.
pub fn shift_item(item: &mut Item, offset_ns: i64) {
    fn header(h: &mut Header, d: i64) {
        h.plant_stamp_ns = shift(h.plant_stamp_ns, d);
        h.sent_ns = shift(h.sent_ns, d);
    }
    match item {
        Item::Control(c) => c.start_mono_ns = shift(c.start_mono_ns, offset_ns),
        Item::Sensors(v) => header(&mut v.header, offset_ns),
        Item::Command(v) => header(&mut v.header, offset_ns),
        Item::ControllerState(v) => header(&mut v.header, offset_ns),
        Item::TimingReport(v) => header(&mut v.header, offset_ns),
        Item::Event(..) | Item::Attach(_) | Item::Stats(_) => {}
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sensors(tick: u64) -> Sensors {
        let mut s = Sensors::default();
        s.header.session_id = 7;
        s.header.tick = tick;
        s.header.seq = tick as u32;
        s.header.plant_stamp_ns = 1_000 + tick;
        s.header.sent_ns = 2_000 + tick;
        s.engine_speed_rad_s = 210.5;
        s.gear = 2;
        s
    }

    #[test]
    fn a_batch_round_trips_every_kind_in_order() {
        let mut w = BatchWriter::new(7);
        let items = vec![
            Item::Control(RigControl::new(7, 123, false)),
            Item::Sensors(sensors(10)),
            Item::Event(Event::ControllerTick, 10),
            Item::Command(ClutchCommand::default()),
            Item::ControllerState(ControllerState::default()),
            Item::TimingReport(TimingReport::default()),
            Item::Event(Event::ControllerDone, 251),
            Item::Attach(br#"{"a":1}"#.to_vec()),
            Item::Stats(b"{}".to_vec()),
        ];
        for i in &items {
            w.push(i);
        }
        assert_eq!(w.len(), items.len());
        let mut got = Vec::new();
        assert_eq!(decode(w.bytes(), 7, |i| got.push(i)), Ok(items.len()));
        assert_eq!(got, items);
        w.clear();
        assert!(w.is_empty());
        assert_eq!(decode(w.bytes(), 7, |_| panic!("empty")), Ok(0));
    }

    #[test]
    fn another_session_or_abi_or_damage_is_refused_whole() {
        let mut w = BatchWriter::new(7);
        w.push(&Item::Sensors(sensors(1)));
        let mut n = 0;
        assert_eq!(
            decode(w.bytes(), 8, |_| n += 1),
            Err(Refused::WrongSession { got: 7 })
        );
        let mut old = BatchWriter::with_abi(7, ABI_VERSION + 1);
        old.push(&Item::Sensors(sensors(1)));
        assert_eq!(
            decode(old.bytes(), 7, |_| n += 1),
            Err(Refused::AbiVersion {
                got: ABI_VERSION + 1
            })
        );
        assert_eq!(decode(b"hello", 7, |_| n += 1), Err(Refused::NotABatch));
        // A second item cut short: nothing of the batch is delivered.
        w.push(&Item::Sensors(sensors(2)));
        let cut = &w.bytes()[..w.bytes().len() - 5];
        assert!(matches!(
            decode(cut, 7, |_| n += 1),
            Err(Refused::BadItem { index: 1, .. })
        ));
        assert_eq!(n, 0);
    }

    #[test]
    fn clock_shifts_are_exact_and_leave_unstamped_fields_alone() {
        let mut item = Item::Sensors(sensors(5));
        shift_item(&mut item, -500);
        let Item::Sensors(s) = &item else { panic!() };
        assert_eq!((s.header.plant_stamp_ns, s.header.sent_ns), (505, 1505));
        shift_item(&mut item, 500);
        assert_eq!(item, Item::Sensors(sensors(5)), "there and back is exact");
        let mut c = Item::Control(RigControl::new(7, 0, false));
        shift_item(&mut c, 1_000);
        assert_eq!(
            c,
            Item::Control(RigControl::new(7, 0, false)),
            "0 = not started"
        );
        assert_eq!(shift(10, -3), 7);
    }
}
