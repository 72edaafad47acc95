//! Deterministic latency and fault injection for one link (sender → receiver).
//!
//! Works in ticks of the receiving loop's clock, so the same faults give the
//! same result in lockstep, inprocess and (up to the OS) realtime runs:
//! ```ignore
//! let mut link: Link<ClutchCommand, 256> = Link::new(&faults, 0.001)?;
//! link.send(tick, cmd);                 // when the sender's message is seen
//! if let Some(d) = link.receive(tick) { /* d.value is what the receiver sees now */ }
//! ```
//!
//! Semantics, in the order they apply:
//! 1. **drop**: with probability `drop_prob` a sent message never arrives.
//! 2. **offset / noise**: `offset` plus a Gaussian sample of std `noise_std`
//!    is added to the message's main value ([`Corruptible`]), at send time.
//! 3. **delay / jitter**: the message arrives `round((delay_ms + J) / period)`
//!    ticks after it was sent, where `J ≥ 0` is drawn per message from
//!    `jitter_dist` with scale `jitter_ms`: uniform on `[0, jitter_ms]`,
//!    half-normal `|N(0, jitter_ms)|`, or exponential with mean `jitter_ms`.
//!    Jitter only adds delay: nothing arrives before the fixed transport delay.
//! 4. **ordering**: the receiver keeps the newest *sent* message that has
//!    arrived; a message overtaken by a newer one is discarded on arrival, as
//!    a receiver checking a sequence counter would do (counted as `superseded`).
//! 5. **stuck**: from sim time `stuck_from_s` on (receiver time), the
//!    receiver sees the main value frozen at what it held then; messages keep
//!    arriving (fresh headers, so watchdogs stay happy), only the value is stuck.
//!
//! Determinism: drops, jitter and noise each draw from their own ChaCha8
//! stream of the same `seed`, so e.g. enabling noise does not change which
//! messages are dropped. The drop and noise draws of a message are taken at
//! a position of their stream given by the message itself ([`draw_key`]:
//! its producer tick and sequence number), not by how many messages the
//! receiver saw before it: a receiver that missed messages (started late,
//! restarted, or a bus that lost one) still drops and corrupts each message
//! exactly as any other run, and `rig replay` recomputes them from the
//! recorded headers alone. With no fault configured the link is an exact
//! pass-through (bit-identical values, zero delay).
//!
//! Allocation: none after [`Link::new`] (fixed array of `CAP` in-flight slots).

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Exp1, StandardNormal};
use serde::{Deserialize, Serialize};

use crate::error::FieldError;
use crate::msg::{ActuatorState, ClutchCommand, Sensors};

/// Where the per-message draws of a message sit in their streams: a mix of
/// the producer's tick and its sequence number (unique per message of a
/// producer, also across a restart, whose sequence starts again at 0 but
/// whose ticks are new; an external sender that leaves `seq` at 0 still
/// gets one key per tick).
pub fn draw_key(tick: u64, seq: u32) -> u64 {
    // splitmix64 finaliser: neighbouring (tick, seq) land far apart.
    let mut z = tick
        .wrapping_mul(0x9E37_79B9_7F4A_7C15)
        .wrapping_add(u64::from(seq))
        .wrapping_add(0xD1B5_4A32_D192_ED03);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Moves `rng` to the block of message `key`: 64 words per message, more
/// than a drop (1) or a Gaussian sample (2 in the common case) takes; a
/// rare longer rejection run overlaps the next block, deterministically.
fn seek(rng: &mut ChaCha8Rng, key: u64) {
    rng.set_word_pos(u128::from(key >> 6) << 6);
}

/// What a link does to a message's value: drop it, or add offset and noise.
#[derive(Debug, Clone)]
struct ValueFaults {
    drop_prob: f64,
    offset: f64,
    noise_std: f64,
    /// Offset or noise configured: values change on the way.
    corrupting: bool,
    drop_rng: ChaCha8Rng,
    noise_rng: ChaCha8Rng,
}

impl ValueFaults {
    /// The message of draw key `key`: `None` if dropped, else its value as
    /// corrupted on the way.
    fn pass<T: Corruptible>(&mut self, key: u64, mut value: T) -> Option<T> {
        if self.drop_prob > 0.0 {
            seek(&mut self.drop_rng, key);
            let u: f64 = self.drop_rng.gen();
            if u < self.drop_prob {
                return None;
            }
        }
        if self.corrupting {
            let noise = if self.noise_std > 0.0 {
                seek(&mut self.noise_rng, key);
                let z: f64 = StandardNormal.sample(&mut self.noise_rng);
                z * self.noise_std
            } else {
                0.0
            };
            value.corrupt(self.offset, noise);
        }
        Some(value)
    }
}

/// Distribution of the extra per-message delay.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum JitterDist {
    #[default]
    Uniform,
    Normal,
    Exponential,
}

/// Fault configuration of one link (scenario TOML `[faults.<link>]`). Every
/// field is optional; the default is a perfect link.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LinkFaults {
    /// Fixed transport delay [ms].
    pub delay_ms: Option<f64>,
    /// Scale of the extra random delay [ms] (see [`JitterDist`]).
    pub jitter_ms: Option<f64>,
    /// Distribution of the extra delay (default uniform).
    pub jitter_dist: Option<JitterDist>,
    /// Probability that a message is lost, in [0, 1].
    pub drop_prob: Option<f64>,
    /// From this sim time on [s] the receiver sees the value frozen.
    pub stuck_from_s: Option<f64>,
    /// Added to the main value (in its unit).
    pub offset: Option<f64>,
    /// Std of Gaussian noise added to the main value (in its unit).
    pub noise_std: Option<f64>,
    /// Seed of the fault random streams (default 0).
    pub seed: Option<u64>,
}

fn check(
    field: &str,
    v: Option<f64>,
    ok: impl Fn(f64) -> bool,
    rule: &str,
) -> Result<(), FieldError> {
    match v {
        Some(x) if !x.is_finite() || !ok(x) => {
            Err(FieldError::new(field, format!("{rule}, got {x}")))
        }
        _ => Ok(()),
    }
}

impl LinkFaults {
    /// Checks every value; the error names the field, e.g.
    /// `"drop_prob: must be in [0, 1], got 1.5"`.
    pub fn validate(&self) -> Result<(), FieldError> {
        check(
            "delay_ms",
            self.delay_ms,
            |x| x >= 0.0,
            "must be a finite number >= 0",
        )?;
        check(
            "jitter_ms",
            self.jitter_ms,
            |x| x >= 0.0,
            "must be a finite number >= 0",
        )?;
        check(
            "drop_prob",
            self.drop_prob,
            |x| (0.0..=1.0).contains(&x),
            "must be in [0, 1]",
        )?;
        check(
            "stuck_from_s",
            self.stuck_from_s,
            |x| x >= 0.0,
            "must be a finite number >= 0",
        )?;
        check("offset", self.offset, |_| true, "must be finite")?;
        check(
            "noise_std",
            self.noise_std,
            |x| x >= 0.0,
            "must be a finite number >= 0",
        )?;
        Ok(())
    }

    /// The same link without its timing (no delay, no jitter): the same drop,
    /// noise and freeze. `rig replay` feeds it, at each receiver step, the
    /// message the recording says that step used: what arrived when is
    /// recorded, what it looked like is recomputed.
    pub fn untimed(&self) -> LinkFaults {
        LinkFaults {
            delay_ms: None,
            jitter_ms: None,
            jitter_dist: None,
            ..self.clone()
        }
    }

    /// True when the link is a perfect pass-through.
    pub fn is_noop(&self) -> bool {
        self.delay_ms.unwrap_or(0.0) == 0.0
            && self.jitter_ms.unwrap_or(0.0) == 0.0
            && self.drop_prob.unwrap_or(0.0) == 0.0
            && self.stuck_from_s.is_none()
            && self.offset.unwrap_or(0.0) == 0.0
            && self.noise_std.unwrap_or(0.0) == 0.0
    }
}

/// A message whose main value can be corrupted and frozen by a [`Link`].
/// The rig's links, with the capacities every mode uses (in-process,
/// lockstep, realtime and the rig's up-front validation), defined once.
/// Sensors and actuator states flow at 1 kHz, commands at 100 Hz.
pub type SensorLink = Link<Sensors, SENSOR_LINK_CAPACITY>;
pub type CommandLink = Link<ClutchCommand, COMMAND_LINK_CAPACITY>;
pub type ActuatorLink = Link<ActuatorState, ACTUATOR_LINK_CAPACITY>;
/// In-flight slots of each link (see the type aliases above).
pub const SENSOR_LINK_CAPACITY: usize = 256;
pub const COMMAND_LINK_CAPACITY: usize = 64;
pub const ACTUATOR_LINK_CAPACITY: usize = 256;

pub trait Corruptible: Copy {
    /// Add `offset + noise` to the main value(s).
    fn corrupt(&mut self, offset: f64, noise: f64);
    /// Take the main value(s) from `frozen`, keep everything else (headers,
    /// timestamps) from `self`. The default freezes the whole value.
    fn freeze_to(&mut self, frozen: &Self) {
        *self = *frozen;
    }
}

impl Corruptible for f64 {
    fn corrupt(&mut self, offset: f64, noise: f64) {
        *self += offset + noise;
    }
}

/// Main value: the wheel-speed sensor (the controllers' feedback signal).
impl Corruptible for Sensors {
    fn corrupt(&mut self, offset: f64, noise: f64) {
        self.wheel_speed_rad_s += offset + noise;
    }
    fn freeze_to(&mut self, frozen: &Self) {
        self.wheel_speed_rad_s = frozen.wheel_speed_rad_s;
    }
}

/// Main value: the clamp-force command.
impl Corruptible for ClutchCommand {
    fn corrupt(&mut self, offset: f64, noise: f64) {
        self.clamp_force_cmd_n += offset + noise;
    }
    fn freeze_to(&mut self, frozen: &Self) {
        self.clamp_force_cmd_n = frozen.clamp_force_cmd_n;
    }
}

/// Main value: the actual clamp force.
impl Corruptible for ActuatorState {
    fn corrupt(&mut self, offset: f64, noise: f64) {
        self.clamp_force_n += offset + noise;
    }
    fn freeze_to(&mut self, frozen: &Self) {
        self.clamp_force_n = frozen.clamp_force_n;
    }
}

/// A message as the receiver sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Delivery<T> {
    pub value: T,
    /// Tick at which it was sent.
    pub send_tick: u64,
    /// Tick at which it arrived.
    pub arrival_tick: u64,
}

/// Counters of one link.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct LinkStats {
    pub sent: u64,
    /// Lost by `drop_prob`.
    pub dropped: u64,
    /// Handed to the receiver as its newest message.
    pub delivered: u64,
    /// Arrived but older than what the receiver already had.
    pub superseded: u64,
    /// Lost because all `CAP` in-flight slots were busy.
    pub overflowed: u64,
    /// Random delays cut to the longest the link can hold (CAP − 1 ticks).
    pub clamped: u64,
}

#[derive(Debug, Clone, Copy)]
struct Slot<T> {
    arrival_tick: u64,
    send_tick: u64,
    /// Send order: breaks ties between messages sent in the same tick (a
    /// realtime receiver drains several per tick), so the newest one wins.
    seq: u64,
    value: T,
}

/// One faulty link carrying `T`, with room for `CAP` messages in flight
/// (with one message per tick, `CAP` must exceed the longest delay in ticks).
#[derive(Debug, Clone)]
pub struct Link<T: Corruptible, const CAP: usize> {
    /// Fixed delay and jitter scale, in (fractional) ticks.
    delay_ticks: f64,
    jitter_ticks: f64,
    jitter_dist: JitterDist,
    stuck_from_tick: Option<u64>,
    values: ValueFaults,
    jitter_rng: ChaCha8Rng,
    slots: [Option<Slot<T>>; CAP],
    latest: Option<Delivery<T>>,
    latest_seq: u64,
    frozen: Option<T>,
    stats: LinkStats,
}

/// `x` rounded up, except that values within 1e-9 of an integer are that
/// integer (so 0.003 s / 0.001 s = 3.0000000000000004 is 3 ticks).
fn ceil_tolerant(x: f64) -> f64 {
    let r = x.round();
    if (x - r).abs() < 1e-9 {
        r
    } else {
        x.ceil()
    }
}

impl<T: Corruptible, const CAP: usize> Link<T, CAP> {
    /// Builds the link for a receiver ticking every `tick_period_s`.
    /// Errors name the field (same wording as [`LinkFaults::validate`]).
    pub fn new(faults: &LinkFaults, tick_period_s: f64) -> Result<Self, FieldError> {
        faults.validate()?;
        if !(tick_period_s.is_finite() && tick_period_s > 0.0) {
            return Err(FieldError::new(
                "tick period",
                format!("must be a finite number > 0 s, got {tick_period_s}"),
            ));
        }
        if CAP == 0 {
            return Err(FieldError::new("link capacity", "must be at least 1"));
        }
        let period_ms = tick_period_s * 1000.0;
        let delay_ticks = faults.delay_ms.unwrap_or(0.0) / period_ms;
        let jitter_ticks = faults.jitter_ms.unwrap_or(0.0) / period_ms;
        let jitter_dist = faults.jitter_dist.unwrap_or_default();
        let max_ticks = (CAP - 1) as f64;
        if delay_ticks.round() > max_ticks {
            return Err(FieldError::new(
                "delay_ms",
                format!(
                    "{} ms is {} ticks, more than this link holds ({} ticks)",
                    faults.delay_ms.unwrap_or(0.0),
                    delay_ticks.round(),
                    CAP - 1
                ),
            ));
        }
        if jitter_dist == JitterDist::Uniform && (delay_ticks + jitter_ticks).round() > max_ticks {
            return Err(FieldError::new(
                "jitter_ms",
                format!(
                    "delay + jitter = {} ms is more than this link holds ({} ticks)",
                    faults.delay_ms.unwrap_or(0.0) + faults.jitter_ms.unwrap_or(0.0),
                    CAP - 1
                ),
            ));
        }
        let seed = faults.seed.unwrap_or(0);
        let stream = |n: u64| {
            let mut r = ChaCha8Rng::seed_from_u64(seed);
            r.set_stream(n);
            r
        };
        let offset = faults.offset.unwrap_or(0.0);
        let noise_std = faults.noise_std.unwrap_or(0.0);
        Ok(Self {
            delay_ticks,
            jitter_ticks,
            jitter_dist,
            stuck_from_tick: faults
                .stuck_from_s
                .map(|s| ceil_tolerant(s / tick_period_s) as u64),
            values: ValueFaults {
                drop_prob: faults.drop_prob.unwrap_or(0.0),
                offset,
                noise_std,
                corrupting: offset != 0.0 || noise_std != 0.0,
                drop_rng: stream(1),
                noise_rng: stream(3),
            },
            jitter_rng: stream(2),
            slots: [None; CAP],
            latest: None,
            latest_seq: 0,
            frozen: None,
            stats: LinkStats::default(),
        })
    }

    /// Delay of the next message in ticks (fixed + drawn jitter, clamped).
    fn draw_delay_ticks(&mut self) -> u64 {
        let j = if self.jitter_ticks > 0.0 {
            let unit: f64 = match self.jitter_dist {
                JitterDist::Uniform => self.jitter_rng.gen::<f64>(),
                JitterDist::Normal => {
                    let z: f64 = StandardNormal.sample(&mut self.jitter_rng);
                    z.abs()
                }
                JitterDist::Exponential => Exp1.sample(&mut self.jitter_rng),
            };
            unit * self.jitter_ticks
        } else {
            0.0
        };
        let d = (self.delay_ticks + j).round();
        let max = (CAP - 1) as f64;
        if d > max {
            self.stats.clamped += 1;
            CAP as u64 - 1
        } else {
            d as u64
        }
    }

    /// The sender emits `value` at `send_tick`, the `n`-th message into this
    /// link (its draw key: `draw_key(send_tick, n)`). Real-time safe.
    pub fn send(&mut self, send_tick: u64, value: T) {
        let key = draw_key(send_tick, self.stats.sent as u32);
        self.send_keyed(send_tick, key, value);
    }

    /// The sender emits `value` at `send_tick`; its drop and noise draws are
    /// those of `key` (see [`draw_key`]). Real-time safe.
    pub fn send_keyed(&mut self, send_tick: u64, key: u64, value: T) {
        self.stats.sent += 1;
        let Some(value) = self.values.pass(key, value) else {
            self.stats.dropped += 1;
            return;
        };
        let arrival_tick = send_tick + self.draw_delay_ticks();
        match self.slots.iter_mut().find(|s| s.is_none()) {
            Some(slot) => {
                *slot = Some(Slot {
                    arrival_tick,
                    send_tick,
                    seq: self.stats.sent,
                    value,
                })
            }
            None => self.stats.overflowed += 1,
        }
    }

    /// What is new for the receiver at `now_tick`: the newest message that
    /// has arrived since the last call, or `None` if nothing new arrived.
    /// Call with non-decreasing ticks. Real-time safe.
    pub fn receive(&mut self, now_tick: u64) -> Option<Delivery<T>> {
        // Freeze the value the receiver holds when the stuck time comes.
        let stuck = self.stuck_from_tick.is_some_and(|s| now_tick >= s);
        if stuck && self.frozen.is_none() {
            self.frozen = self.latest.map(|d| d.value);
        }

        let mut newest: Option<Slot<T>> = None;
        for slot in self.slots.iter_mut() {
            if let Some(s) = *slot {
                if s.arrival_tick <= now_tick {
                    *slot = None;
                    match newest {
                        Some(n) if (n.send_tick, n.seq) >= (s.send_tick, s.seq) => {
                            self.stats.superseded += 1
                        }
                        Some(_) => {
                            self.stats.superseded += 1;
                            newest = Some(s);
                        }
                        None => newest = Some(s),
                    }
                }
            }
        }
        let s = newest?;
        if self
            .latest
            .is_some_and(|l| (l.send_tick, self.latest_seq) >= (s.send_tick, s.seq))
        {
            self.stats.superseded += 1;
            return None;
        }
        let mut value = s.value;
        if stuck {
            match &self.frozen {
                Some(f) => value.freeze_to(f),
                None => self.frozen = Some(value),
            }
        }
        let d = Delivery {
            value,
            send_tick: s.send_tick,
            arrival_tick: now_tick,
        };
        self.latest = Some(d);
        self.latest_seq = s.seq;
        self.stats.delivered += 1;
        Some(d)
    }

    /// The newest message the receiver holds (what a "latest value" reader uses).
    pub fn latest(&self) -> Option<Delivery<T>> {
        self.latest
    }

    pub fn stats(&self) -> LinkStats {
        self.stats
    }

    /// Messages sent but not yet handed to the receiver.
    pub fn in_flight(&self) -> usize {
        self.slots.iter().filter(|s| s.is_some()).count()
    }
}

/// Fault injection per link, named by sender → receiver.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Links {
    /// plant sensors → controller.
    pub sensors_controller: LinkFaults,
    /// controller clamp-force command → actuator.
    pub controller_actuator: LinkFaults,
    /// actuator clamp force → plant.
    pub actuator_plant: LinkFaults,
    /// controller engine-torque limit → plant (engine-side baseline).
    pub controller_plant: LinkFaults,
}

impl Links {
    pub fn validate(&self) -> Result<(), FieldError> {
        for (name, l) in self.iter() {
            l.validate()
                .map_err(|e| e.under(&format!("links.{name}")))?;
        }
        Ok(())
    }
    /// Every section without its timing ([`LinkFaults::untimed`]).
    pub fn untimed(&self) -> Links {
        Links {
            sensors_controller: self.sensors_controller.untimed(),
            controller_actuator: self.controller_actuator.untimed(),
            actuator_plant: self.actuator_plant.untimed(),
            controller_plant: self.controller_plant.untimed(),
        }
    }
    pub fn iter(&self) -> [(&'static str, &LinkFaults); 4] {
        [
            ("sensors_controller", &self.sensors_controller),
            ("controller_actuator", &self.controller_actuator),
            ("actuator_plant", &self.actuator_plant),
            ("controller_plant", &self.controller_plant),
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::alloc_count::thread_allocations;

    const DT: f64 = 0.001;

    /// Sends `f(t)` every tick for `n` ticks (receive before send, as a loop
    /// would), returning what the receiver got at each tick.
    fn run<const CAP: usize>(faults: &LinkFaults, n: u64) -> Vec<Option<Delivery<f64>>> {
        let mut link: Link<f64, CAP> = Link::new(faults, DT).unwrap();
        (0..n)
            .map(|t| {
                link.send(t, t as f64);
                link.receive(t)
            })
            .collect()
    }

    /// What a message looks like after the link (dropped or not, its noise)
    /// depends on the message, not on which others the receiver saw: a
    /// receiver that started late and missed every third message gets, for
    /// each message it did see, exactly what a receiver of all of them got.
    #[test]
    fn draws_depend_on_the_message_not_on_what_else_arrived() {
        let faults = LinkFaults {
            drop_prob: Some(0.3),
            noise_std: Some(1.0),
            offset: Some(0.25),
            seed: Some(4),
            ..Default::default()
        };
        let mut all: Link<f64, 4> = Link::new(&faults, DT).unwrap();
        let mut some: Link<f64, 4> = Link::new(&faults, DT).unwrap();
        let (mut compared, mut dropped) = (0, 0);
        for t in 0..2000u64 {
            let key = draw_key(t, t as u32);
            all.send_keyed(t, key, 0.0);
            let a = all.receive(t);
            if t >= 100 && t % 3 != 0 {
                some.send_keyed(t, key, 0.0);
                let b = some.receive(t);
                assert_eq!(
                    a.map(|d| d.value.to_bits()),
                    b.map(|d| d.value.to_bits()),
                    "t {t}"
                );
                compared += 1;
                dropped += usize::from(b.is_none());
            }
        }
        assert!(compared > 1000 && dropped > 200, "{compared} {dropped}");
        // Distinct messages get distinct draws (no collapsed key).
        let keys: std::collections::HashSet<u64> = (0..10_000u64)
            .map(|t| draw_key(t, (t % 7) as u32))
            .collect();
        assert_eq!(keys.len(), 10_000);
    }

    /// `rig replay`: the untimed link, fed at each receiver step only the
    /// message the timed one delivered then, delivers the same value —
    /// drops, offset, noise and a freeze included.
    #[test]
    fn an_untimed_link_fed_what_arrived_delivers_what_the_link_did() {
        let faults = LinkFaults {
            delay_ms: Some(1.0),
            jitter_ms: Some(4.0),
            drop_prob: Some(0.2),
            offset: Some(0.5),
            noise_std: Some(2.0),
            stuck_from_s: Some(0.3),
            seed: Some(9),
            ..Default::default()
        };
        let mut link: Link<f64, 16> = Link::new(&faults, DT).unwrap();
        let mut untimed: Link<f64, 16> = Link::new(&faults.untimed(), DT).unwrap();
        let mut delivered = 0;
        for t in 0..500u64 {
            link.send(t, t as f64);
            let d = link.receive(t);
            if let Some(d) = d {
                let sent = d.send_tick;
                untimed.send_keyed(t, draw_key(sent, sent as u32), sent as f64);
            }
            let u = untimed.receive(t);
            assert_eq!(
                d.map(|d| d.value.to_bits()),
                u.map(|u| u.value.to_bits()),
                "tick {t}"
            );
            delivered += usize::from(d.is_some());
        }
        assert!(delivered > 100 && link.stats().dropped > 50);
        assert_eq!(untimed.stats().dropped, 0, "what arrived was not dropped");
    }

    #[test]
    fn no_faults_is_an_exact_passthrough() {
        let out = run::<4>(&LinkFaults::default(), 100);
        for (t, d) in out.iter().enumerate() {
            let d = d.unwrap();
            assert_eq!(d.value.to_bits(), (t as f64).to_bits());
            assert_eq!(d.send_tick, t as u64);
        }
    }

    #[test]
    fn fixed_delay_shifts_by_exactly_d_ticks() {
        for d in [1u64, 3, 7, 20] {
            let f = LinkFaults {
                delay_ms: Some(d as f64),
                ..Default::default()
            };
            let out = run::<32>(&f, 100);
            for (t, r) in out.iter().enumerate() {
                let t = t as u64;
                if t < d {
                    assert!(r.is_none(), "d={d}: tick {t} saw {r:?}");
                } else {
                    let r = r.unwrap();
                    assert_eq!(r.send_tick, t - d, "d={d}");
                    assert_eq!(r.value, (t - d) as f64);
                }
            }
        }
        // a delay given in ms on a 10 ms receiver tick: 30 ms = 3 ticks
        let f = LinkFaults {
            delay_ms: Some(30.0),
            ..Default::default()
        };
        let mut link: Link<f64, 8> = Link::new(&f, 0.01).unwrap();
        link.send(0, 1.0);
        assert!(link.receive(2).is_none());
        assert_eq!(link.receive(3).unwrap().value, 1.0);
    }

    #[test]
    fn drop_prob_one_yields_nothing_and_zero_drops_nothing() {
        let f = LinkFaults {
            drop_prob: Some(1.0),
            ..Default::default()
        };
        let mut link: Link<f64, 4> = Link::new(&f, DT).unwrap();
        for t in 0..1000 {
            link.send(t, 1.0);
            assert!(link.receive(t).is_none());
        }
        assert_eq!(link.stats().dropped, 1000);
        assert!(link.latest().is_none());

        let f = LinkFaults {
            drop_prob: Some(0.0),
            seed: Some(9),
            ..Default::default()
        };
        assert!(run::<4>(&f, 1000).iter().all(Option::is_some));
    }

    #[test]
    fn drop_rate_is_about_right() {
        let f = LinkFaults {
            drop_prob: Some(0.25),
            seed: Some(1),
            ..Default::default()
        };
        let got = run::<4>(&f, 20_000).iter().filter(|d| d.is_some()).count();
        let frac = 1.0 - got as f64 / 20_000.0;
        assert!((frac - 0.25).abs() < 0.02, "drop fraction {frac}");
    }

    #[test]
    fn newest_of_several_sent_in_one_tick_wins() {
        // A realtime receiver drains ten samples in one cycle: it must get the last.
        let mut link: Link<f64, 32> = Link::new(&LinkFaults::default(), 1e-3).unwrap();
        for v in 0..10 {
            link.send(100, v as f64);
        }
        assert_eq!(link.receive(100).unwrap().value, 9.0);
        for v in 10..20 {
            link.send(110, v as f64);
        }
        assert_eq!(link.receive(110).unwrap().value, 19.0);
    }

    #[test]
    fn same_seed_same_sequence_other_seed_differs() {
        let f = |seed| LinkFaults {
            jitter_ms: Some(5.0),
            jitter_dist: Some(JitterDist::Exponential),
            drop_prob: Some(0.1),
            noise_std: Some(0.5),
            seed: Some(seed),
            ..Default::default()
        };
        let bits = |v: &[Option<Delivery<f64>>]| -> Vec<Option<(u64, u64)>> {
            v.iter()
                .map(|d| d.map(|d| (d.send_tick, d.value.to_bits())))
                .collect()
        };
        let a = bits(&run::<64>(&f(42), 2000));
        let b = bits(&run::<64>(&f(42), 2000));
        let c = bits(&run::<64>(&f(43), 2000));
        assert_eq!(a, b);
        assert_ne!(a, c);
    }

    #[test]
    fn noise_does_not_change_the_drop_pattern() {
        let base = LinkFaults {
            drop_prob: Some(0.3),
            seed: Some(5),
            ..Default::default()
        };
        let noisy = LinkFaults {
            noise_std: Some(1.0),
            ..base.clone()
        };
        let pattern = |f: &LinkFaults| {
            run::<4>(f, 500)
                .iter()
                .map(|d| d.map(|d| d.send_tick))
                .collect::<Vec<_>>()
        };
        assert_eq!(pattern(&base), pattern(&noisy));
    }

    #[test]
    fn jitter_stays_within_bounds_and_never_goes_backwards() {
        let f = LinkFaults {
            delay_ms: Some(2.0),
            jitter_ms: Some(4.0),
            seed: Some(3),
            ..Default::default()
        };
        let out = run::<16>(&f, 5000);
        let mut last = None;
        let mut delays = std::collections::BTreeSet::new();
        for d in out.iter().flatten() {
            let delay = d.arrival_tick - d.send_tick;
            assert!((2..=6).contains(&delay), "delay {delay}");
            delays.insert(delay);
            if let Some(l) = last {
                assert!(d.send_tick > l, "receiver went back in time");
            }
            last = Some(d.send_tick);
        }
        assert!(
            delays.len() >= 4,
            "jitter should spread the delay: {delays:?}"
        );
    }

    #[test]
    fn superseded_messages_are_discarded() {
        // Exponential jitter reorders messages; the receiver must only move forward.
        let f = LinkFaults {
            jitter_ms: Some(3.0),
            jitter_dist: Some(JitterDist::Normal),
            seed: Some(8),
            ..Default::default()
        };
        let mut link: Link<f64, 32> = Link::new(&f, DT).unwrap();
        for t in 0..3000 {
            link.send(t, t as f64);
            link.receive(t);
        }
        let s = link.stats();
        assert!(s.superseded > 0);
        assert_eq!(
            s.sent,
            s.delivered + s.superseded + s.dropped + s.overflowed + link.in_flight() as u64
        );
    }

    #[test]
    fn offset_and_noise_apply_to_the_main_value_only() {
        let f = LinkFaults {
            offset: Some(10.0),
            ..Default::default()
        };
        let mut link: Link<ClutchCommand, 2> = Link::new(&f, DT).unwrap();
        let cmd = ClutchCommand {
            clamp_force_cmd_n: 1000.0,
            engine_torque_limit_nm: 50.0,
            ..Default::default()
        };
        link.send(0, cmd);
        let got = link.receive(0).unwrap().value;
        assert_eq!(got.clamp_force_cmd_n, 1010.0);
        assert_eq!(got.engine_torque_limit_nm, 50.0);

        let f = LinkFaults {
            noise_std: Some(2.0),
            seed: Some(1),
            ..Default::default()
        };
        let mut link: Link<f64, 2> = Link::new(&f, DT).unwrap();
        let n = 20_000;
        let (mut sum, mut sq) = (0.0, 0.0);
        for t in 0..n {
            link.send(t, 0.0);
            let v = link.receive(t).unwrap().value;
            sum += v;
            sq += v * v;
        }
        let mean = sum / n as f64;
        let std = (sq / n as f64 - mean * mean).sqrt();
        assert!(mean.abs() < 0.1, "mean {mean}");
        assert!((std - 2.0).abs() < 0.1, "std {std}");
    }

    #[test]
    fn stuck_freezes_the_value_but_keeps_headers_fresh() {
        let f = LinkFaults {
            stuck_from_s: Some(0.005),
            ..Default::default()
        };
        let mut link: Link<Sensors, 2> = Link::new(&f, DT).unwrap();
        for t in 0..10u64 {
            let mut s = Sensors::default();
            s.header.tick = t;
            s.wheel_speed_rad_s = t as f64;
            s.engine_speed_rad_s = 100.0 + t as f64;
            link.send(t, s);
            let got = link.receive(t).unwrap().value;
            assert_eq!(got.header.tick, t, "header stays fresh");
            assert_eq!(
                got.engine_speed_rad_s,
                100.0 + t as f64,
                "other fields untouched"
            );
            // held value at tick 5 is the tick-4 value → frozen at 4.0
            let expect = if t >= 5 { 4.0 } else { t as f64 };
            assert_eq!(got.wheel_speed_rad_s, expect, "tick {t}");
        }
        // stuck before anything arrived: the first arrival is what sticks
        let f = LinkFaults {
            stuck_from_s: Some(0.0),
            delay_ms: Some(2.0),
            ..Default::default()
        };
        let mut link: Link<f64, 4> = Link::new(&f, DT).unwrap();
        let mut seen = vec![];
        for t in 0..6u64 {
            link.send(t, t as f64 * 10.0);
            if let Some(d) = link.receive(t) {
                seen.push(d.value);
            }
        }
        assert_eq!(seen, vec![0.0; 4]);
    }

    #[test]
    fn validate_names_the_field() {
        let e = LinkFaults {
            drop_prob: Some(1.5),
            ..Default::default()
        }
        .validate()
        .unwrap_err();
        assert_eq!(e.to_string(), "drop_prob: must be in [0, 1], got 1.5");
        let e = LinkFaults {
            delay_ms: Some(-1.0),
            ..Default::default()
        }
        .validate()
        .unwrap_err();
        assert_eq!(e.key, "delay_ms", "{e}");
        let e = LinkFaults {
            noise_std: Some(f64::NAN),
            ..Default::default()
        }
        .validate()
        .unwrap_err();
        assert_eq!(e.key, "noise_std", "{e}");
        let e = LinkFaults {
            offset: Some(f64::INFINITY),
            ..Default::default()
        }
        .validate()
        .unwrap_err();
        assert_eq!(e.key, "offset", "{e}");
        assert!(LinkFaults::default().validate().is_ok());
        assert!(LinkFaults::default().is_noop());
        // capacity too small for the delay
        let e = Link::<f64, 4>::new(
            &LinkFaults {
                delay_ms: Some(10.0),
                ..Default::default()
            },
            DT,
        )
        .unwrap_err();
        assert_eq!(e.key, "delay_ms", "{e}");
        let e = Link::<f64, 4>::new(
            &LinkFaults {
                jitter_ms: Some(10.0),
                ..Default::default()
            },
            DT,
        )
        .unwrap_err();
        assert_eq!(e.key, "jitter_ms", "{e}");
        assert!(Link::<f64, 4>::new(&LinkFaults::default(), 0.0).is_err());
    }

    #[test]
    fn deserializes_from_toml_and_rejects_typos() {
        let f: LinkFaults =
            toml::from_str("delay_ms = 5\njitter_ms = 1.5\njitter_dist = \"normal\"\nseed = 7")
                .unwrap();
        assert_eq!(f.delay_ms, Some(5.0));
        assert_eq!(f.jitter_dist, Some(JitterDist::Normal));
        assert_eq!(f.seed, Some(7));
        assert!(toml::from_str::<LinkFaults>("delay = 5").is_err());
        assert!(toml::from_str::<LinkFaults>("jitter_dist = \"gauss\"").is_err());
    }

    #[test]
    fn send_and_receive_do_not_allocate() {
        let f = LinkFaults {
            delay_ms: Some(3.0),
            jitter_ms: Some(2.0),
            jitter_dist: Some(JitterDist::Normal),
            drop_prob: Some(0.1),
            noise_std: Some(1.0),
            offset: Some(0.5),
            stuck_from_s: Some(0.5),
            seed: Some(1),
        };
        let mut link: Link<Sensors, 64> = Link::new(&f, DT).unwrap();
        let before = thread_allocations();
        for t in 0..2000u64 {
            link.send(t, Sensors::default());
            std::hint::black_box(link.receive(t));
        }
        assert_eq!(thread_allocations(), before);
    }
}
