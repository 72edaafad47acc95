//! The link ages computed as the record comes, a window of the recording
//! at a time, in bounded memory but for the ages themselves (their exact
//! quantiles need every value: 8 bytes per use, 24 per sample's first use,
//! by those sizes ~160 MB for an hour's three links). What is kept of the producer's
//! samples is the newest [`HELD`] and the one the consumer used last; a
//! step's use waits while what it is cannot be told yet (its sample not
//! yet read, or the producer's newest, which is "after the end" only if no
//! later one comes). The figures equal the whole record's
//! (`link_ages_batch` in the tests, the computation before this one).

use std::collections::{BTreeMap, HashMap, VecDeque};

use hil_core::msg::Consumed;

use super::{AgeStats, LinkAges, Stamp, LINKS};
use crate::trace::RunTrace;

/// Producer samples kept behind the newest, for the uses still to come (a
/// link's delay or a consumer's restart reaches back milliseconds; 5000
/// samples are 5 s of the 1 kHz topics, 50 s of the ECU's commands).
const HELD: usize = 5_000;

/// A used sample the producer is this many ticks past without having sent
/// it is not in the recording (the producer's samples come in tick order).
const UNKNOWN_AFTER_TICKS: u64 = 1_000;

/// How far past a consumer step's simulated time the producer's samples
/// are taken in before the step is told (a late step can use a sample the
/// producer stamped after the step's own tick).
const LOOKAHEAD_NS: u64 = 1_000_000_000;

/// No stamp on the consumer's step (in-process).
const UNSTAMPED: i64 = i64::MIN;

/// A sample's first use, for its age at the step's release (known once the
/// consumer's smallest offset over the run is).
#[derive(Debug, Clone, Copy)]
struct FirstUse {
    age_ns: u64,
    /// The step's `sent_ns − sim_time_ns` ([`UNSTAMPED`]: none).
    offset_ns: i64,
    sim_time_ns: u64,
}

/// The step's `sent_ns − sim_time_ns`, where it is stamped.
fn offset(h: &Stamp) -> Option<i64> {
    (h.sent_ns > 0).then(|| h.sent_ns as i64 - h.sim_time_ns as i64)
}

/// One link's ages, reuses and skips as its samples and uses come.
#[derive(Debug)]
struct LinkAcc {
    /// Producer samples per consumer step (consumer period / producer period).
    samples_per_step: f64,
    /// The consumer's steps are released on its own schedule (not an
    /// external ECU): its lateness can be told from its stamps.
    on_schedule: bool,
    /// Producer samples so far; the simulated times of its first two.
    produced: usize,
    first_sim_ns: [Option<u64>; 2],
    /// Its newest samples, `recent[0]` being sample `recent_base`, and
    /// where each (seq, tick) is (the last sample with it).
    recent: VecDeque<Stamp>,
    recent_base: usize,
    keys: HashMap<(u32, u64), usize>,
    newest_tick: Option<u64>,
    /// Consumer steps not yet told, in order.
    pending: VecDeque<(Stamp, Consumed)>,
    /// The smallest offset of any consumer step.
    best_offset_ns: Option<i64>,
    /// The sample the last told step used.
    prev: Option<(usize, Stamp)>,
    /// Steps the current sample has been held (consumer faster than producer).
    held: u64,
    out: LinkAges,
    fresh_max_ns: Option<u64>,
    ages_us: Vec<f64>,
    first_uses: Vec<FirstUse>,
}

impl LinkAcc {
    fn new(samples_per_step: f64, on_schedule: bool) -> Self {
        LinkAcc {
            samples_per_step,
            on_schedule,
            produced: 0,
            first_sim_ns: [None; 2],
            recent: VecDeque::new(),
            recent_base: 0,
            keys: HashMap::new(),
            newest_tick: None,
            pending: VecDeque::new(),
            best_offset_ns: None,
            prev: None,
            held: 0,
            out: LinkAges::default(),
            fresh_max_ns: None,
            ages_us: Vec::new(),
            first_uses: Vec::new(),
        }
    }

    /// The producer's next sample.
    fn produce(&mut self, s: Stamp) {
        let i = self.produced;
        if let Some(slot) = self.first_sim_ns.iter_mut().find(|t| t.is_none()) {
            *slot = Some(s.sim_time_ns);
        }
        self.produced += 1;
        self.keys.insert((s.seq, s.tick), i);
        self.recent.push_back(s);
        self.newest_tick = Some(self.newest_tick.map_or(s.tick, |t| t.max(s.tick)));
        while self.recent.len() > HELD {
            let Some(old) = self.recent.pop_front() else {
                break;
            };
            let key = (old.seq, old.tick);
            if self.keys.get(&key) == Some(&self.recent_base) {
                self.keys.remove(&key);
            }
            self.recent_base += 1;
        }
    }

    /// The consumer's next step and the sample it used.
    fn consume(&mut self, step: Stamp, used: Consumed) {
        if let Some(o) = offset(&step) {
            self.best_offset_ns = Some(self.best_offset_ns.map_or(o, |b| b.min(o)));
        }
        self.pending.push_back((step, used));
    }

    /// The next part of the record: the producer's samples and the
    /// consumer's steps of it, each in order, taken in together by
    /// simulated time (so the samples a step uses are still held).
    fn feed(
        &mut self,
        produced: &mut dyn Iterator<Item = Stamp>,
        uses: &mut dyn Iterator<Item = (Stamp, Consumed)>,
    ) {
        let mut produced = produced.peekable();
        for (step, used) in uses {
            let horizon = step.sim_time_ns.saturating_add(LOOKAHEAD_NS);
            while let Some(s) = produced.next_if(|s| s.sim_time_ns <= horizon) {
                self.produce(s);
            }
            self.consume(step, used);
            self.tell(false);
        }
        produced.for_each(|s| self.produce(s));
        self.tell(false);
    }

    /// The producer's period, from its simulated stamps.
    fn producer_period_ns(&self) -> Option<u64> {
        match self.first_sim_ns {
            [Some(a), Some(b)] => Some(b.saturating_sub(a)).filter(|p| *p > 0),
            _ => None,
        }
    }

    /// Tells every pending step that can be told (`at_end`: the record is
    /// whole, all of them).
    fn tell(&mut self, at_end: bool) {
        while let Some(&(consumer, used)) = self.pending.front() {
            let Some(key) = used.key() else {
                self.pending.pop_front();
                continue;
            };
            let found = match self.keys.get(&key) {
                Some(&i) => Some((i, self.recent[i - self.recent_base])),
                None => self.prev.filter(|(_, p)| (p.seq, p.tick) == key),
            };
            let Some((i, producer)) = found else {
                let gone = at_end
                    || self
                        .newest_tick
                        .is_some_and(|t| t >= key.1.saturating_add(UNKNOWN_AFTER_TICKS));
                if !gone {
                    break;
                }
                self.pending.pop_front();
                self.out.uses += 1;
                self.out.unknown += 1;
                continue;
            };
            let age_ns = if consumer.sent_ns > 0 && producer.sent_ns > 0 {
                consumer.sent_ns.saturating_sub(producer.sent_ns)
            } else {
                consumer.sim_time_ns.saturating_sub(producer.sim_time_ns)
            };
            if i + 1 == self.produced {
                let period = self.producer_period_ns();
                // The producer's newest, older than its period: the
                // consumer running on past the producer's end, if no later
                // sample comes.
                if !at_end && period.is_none_or(|p| age_ns > p) {
                    break;
                }
                if period.is_some_and(|p| age_ns > p) {
                    self.pending.pop_front();
                    self.out.uses += 1;
                    self.out.after_end += 1;
                    continue;
                }
            }
            self.pending.pop_front();
            self.out.uses += 1;
            self.step(consumer, i, producer, age_ns);
        }
    }

    /// A step that used producer sample `i`, `age_ns` old.
    fn step(&mut self, consumer: Stamp, i: usize, producer: Stamp, age_ns: u64) {
        self.ages_us.push(age_ns as f64 * 1e-3);
        let prev = self.prev.map(|(p, _)| p);
        if prev != Some(i) {
            if self.fresh_max_ns.is_none_or(|m| age_ns > m) {
                self.fresh_max_ns = Some(age_ns);
                self.out.fresh_max_at_s = Some(consumer.sim_time_ns as f64 * 1e-9);
            }
            self.first_uses.push(FirstUse {
                age_ns,
                offset_ns: offset(&consumer).unwrap_or(UNSTAMPED),
                sim_time_ns: consumer.sim_time_ns,
            });
        }
        if let Some(p) = prev {
            let sps = self.samples_per_step;
            let new = i.saturating_sub(p);
            if new == 0 {
                self.held += 1;
                let hold_for = (1.0 / sps).round().max(1.0) as u64;
                if sps >= 1.0 || self.held >= hold_for {
                    self.out.reused += 1;
                }
            } else {
                self.held = 0;
                let due = if sps >= 1.0 {
                    sps.round().max(1.0) as usize
                } else {
                    1
                };
                self.out.skipped += new.saturating_sub(due) as u64;
            }
        }
        self.prev = Some((i, producer));
    }

    /// The link's figures, the record being whole.
    fn finish(mut self) -> LinkAges {
        self.tell(true);
        // How late each step sent against its schedule: its offset less
        // the smallest over the run (its release offset and shortest step);
        // none where no step is stamped or keeps a schedule of its own.
        let best = self.best_offset_ns.filter(|_| self.on_schedule);
        let mut release_max: Option<u64> = None;
        let mut at_release = Vec::with_capacity(self.first_uses.len());
        for u in &self.first_uses {
            let late_ns = match best {
                Some(b) if u.offset_ns != UNSTAMPED => (u.offset_ns - b) as u64,
                _ => 0,
            };
            let release_ns = u.age_ns.saturating_sub(late_ns);
            if release_max.is_none_or(|m| release_ns > m) {
                release_max = Some(release_ns);
                self.out.fresh_release_max_at_s = Some(u.sim_time_ns as f64 * 1e-9);
            }
            at_release.push(release_ns as f64 * 1e-3);
        }
        let fresh = self
            .first_uses
            .iter()
            .map(|u| u.age_ns as f64 * 1e-3)
            .collect();
        self.out.age_us = stats(self.ages_us);
        self.out.fresh_age_us = stats(fresh);
        self.out.fresh_release_age_us = stats(at_release);
        self.out
    }
}

/// The value at quantile `q` of sorted `v` (nearest rank).
fn quantile(v: &[f64], q: f64) -> f64 {
    let i = ((v.len() as f64 * q).ceil() as usize).clamp(1, v.len()) - 1;
    v[i]
}

fn stats(mut v: Vec<f64>) -> Option<AgeStats> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    Some(AgeStats {
        p50: quantile(&v, 0.5),
        p99: quantile(&v, 0.99),
        max: v[v.len() - 1],
    })
}

/// Ages, reuses and skips of one link. `produced`: the producer's headers in
/// the order it sent them; `uses`: per consumer step, its header and the
/// sample it used; `samples_per_step`: producer samples per consumer step
/// (consumer period / producer period); `on_schedule`: the consumer's steps
/// are released on its own periodic schedule (every loop of the rig; not an
/// external ECU), so its lateness can be told from its stamps.
pub fn link_ages(
    produced: &[Stamp],
    uses: &[(Stamp, Consumed)],
    samples_per_step: f64,
    on_schedule: bool,
) -> LinkAges {
    let mut acc = LinkAcc::new(samples_per_step, on_schedule);
    acc.feed(&mut produced.iter().copied(), &mut uses.iter().copied());
    acc.finish()
}

/// The link ages of a record given in parts (a recording read window by
/// window), each producer's samples and each consumer's steps with the
/// sample they used: [`LINKS`] in order.
#[derive(Debug)]
pub struct LinkInputs {
    links: [LinkAcc; 3],
}

impl LinkInputs {
    /// `controller_period_ticks`: the ECU's period in plant ticks (the
    /// plant and the actuator step every tick); `external_ecu`: the ECU is
    /// not the rig's (it keeps no schedule the rig knows: its ages are
    /// taken at its steps' actual times).
    pub fn new(controller_period_ticks: u64, external_ecu: bool) -> Self {
        let period = controller_period_ticks.max(1) as f64;
        LinkInputs {
            links: [
                LinkAcc::new(period, !external_ecu),
                LinkAcc::new(1.0 / period, true),
                LinkAcc::new(1.0, true),
            ],
        }
    }

    /// The next part of the record (each topic's messages after the ones
    /// added before).
    pub fn add(&mut self, trace: &RunTrace) {
        let [sensors_ecu, commands_actuator, actuator_plant] = &mut self.links;
        sensors_ecu.feed(
            &mut trace.sensors.iter().map(|s| Stamp::from(&s.header)),
            &mut trace
                .command
                .iter()
                .map(|c| (Stamp::from(&c.header), c.sensors_used)),
        );
        commands_actuator.feed(
            &mut trace.command.iter().map(|c| Stamp::from(&c.header)),
            &mut trace
                .actuator
                .iter()
                .map(|a| (Stamp::from(&a.header), a.command_used)),
        );
        actuator_plant.feed(
            &mut trace.actuator.iter().map(|a| Stamp::from(&a.header)),
            &mut trace
                .plant
                .iter()
                .map(|p| (Stamp::from(&p.header), p.actuator_used)),
        );
    }

    /// Every link of [`LINKS`], the record being whole.
    pub fn ages(self) -> BTreeMap<String, LinkAges> {
        LINKS
            .into_iter()
            .zip(self.links)
            .map(|(name, l)| (name.to_string(), l.finish()))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use std::collections::HashMap;

    use super::*;

    /// How late each consumer step sent against its schedule [ns]: its
    /// `sent_ns − sim_time_ns` less the smallest over the run (its release
    /// offset and shortest step). `None` where the steps carry no stamps or keep
    /// no schedule of their own (`on_schedule` false: an external ECU).
    fn step_lateness_ns(uses: &[(Stamp, Consumed)], on_schedule: bool) -> Option<Vec<u64>> {
        let offset = |h: &Stamp| (h.sent_ns > 0).then(|| h.sent_ns as i128 - h.sim_time_ns as i128);
        let best = uses.iter().filter_map(|(c, _)| offset(c)).min()?;
        on_schedule.then(|| {
            uses.iter()
                .map(|(c, _)| offset(c).map_or(0, |o| (o - best) as u64))
                .collect()
        })
    }

    /// Ages, reuses and skips of one link. `produced`: the producer's headers in
    /// the order it sent them; `uses`: per consumer step, its header and the
    /// sample it used; `samples_per_step`: producer samples per consumer step
    /// (consumer period / producer period); `on_schedule`: the consumer's steps
    /// are released on its own periodic schedule (every loop of the rig; not an
    /// external ECU), so its lateness can be told from its stamps.
    pub(super) fn link_ages_batch(
        produced: &[Stamp],
        uses: &[(Stamp, Consumed)],
        samples_per_step: f64,
        on_schedule: bool,
    ) -> LinkAges {
        let index: HashMap<(u32, u64), (usize, &Stamp)> = produced
            .iter()
            .enumerate()
            .map(|(i, h)| ((h.seq, h.tick), (i, h)))
            .collect();
        // The producer's period, from its simulated stamps.
        let producer_period_ns = match produced {
            [a, b, ..] => Some(b.sim_time_ns.saturating_sub(a.sim_time_ns)).filter(|p| *p > 0),
            _ => None,
        };
        let mut out = LinkAges::default();
        let mut ages = Vec::with_capacity(uses.len());
        let mut fresh = Vec::with_capacity(uses.len());
        let mut at_release = Vec::with_capacity(uses.len());
        let lateness = step_lateness_ns(uses, on_schedule);
        let mut prev: Option<usize> = None;
        let mut fresh_max: Option<u64> = None;
        let mut release_max: Option<u64> = None;
        // Steps the current sample has been held (consumer faster than producer).
        let mut held = 0u64;
        let hold_for = (1.0 / samples_per_step).round().max(1.0) as u64;
        let per_step = samples_per_step.round().max(1.0) as usize;
        for (step, (consumer, used)) in uses.iter().enumerate() {
            let Some(key) = used.key() else { continue };
            out.uses += 1;
            let Some(&(i, producer)) = index.get(&key) else {
                out.unknown += 1;
                continue;
            };
            let age_ns = if consumer.sent_ns > 0 && producer.sent_ns > 0 {
                consumer.sent_ns.saturating_sub(producer.sent_ns)
            } else {
                consumer.sim_time_ns.saturating_sub(producer.sim_time_ns)
            };
            if i + 1 == produced.len() && producer_period_ns.is_some_and(|p| age_ns > p) {
                out.after_end += 1;
                continue;
            }
            ages.push(age_ns as f64 * 1e-3);
            if prev != Some(i) {
                if fresh_max.is_none_or(|m| age_ns > m) {
                    fresh_max = Some(age_ns);
                    out.fresh_max_at_s = Some(consumer.sim_time_ns as f64 * 1e-9);
                }
                fresh.push(age_ns as f64 * 1e-3);
                let late_ns = lateness.as_ref().map_or(0, |l| l[step]);
                let release_ns = age_ns.saturating_sub(late_ns);
                if release_max.is_none_or(|m| release_ns > m) {
                    release_max = Some(release_ns);
                    out.fresh_release_max_at_s = Some(consumer.sim_time_ns as f64 * 1e-9);
                }
                at_release.push(release_ns as f64 * 1e-3);
            }
            if let Some(p) = prev {
                let new = i.saturating_sub(p);
                if new == 0 {
                    held += 1;
                    if samples_per_step >= 1.0 || held >= hold_for {
                        out.reused += 1;
                    }
                } else {
                    held = 0;
                    let due = if samples_per_step >= 1.0 { per_step } else { 1 };
                    out.skipped += new.saturating_sub(due) as u64;
                }
            }
            prev = Some(i);
        }
        out.age_us = stats(ages);
        out.fresh_age_us = stats(fresh);
        out.fresh_release_age_us = stats(at_release);
        out
    }

    /// A link's record from a seeded generator: jittered stamps, a delay
    /// that varies, reuses, skips, samples stamped after the step that uses
    /// them, steps without a sample, used samples the record lost, and a
    /// consumer running past the producer's end.
    fn record(seed: u64, per_step: u64, n: u64) -> (Vec<Stamp>, Vec<(Stamp, Consumed)>) {
        let mut x = seed;
        let mut rnd = move |m: u64| {
            x = x
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (x >> 33) % m
        };
        let produced: Vec<Stamp> = (0..n)
            .map(|k| Stamp {
                seq: k as u32,
                tick: k,
                sim_time_ns: k * 1_000_000,
                sent_ns: 5_000_000_000 + k * 1_000_000 + 200_000 + rnd(300_000),
            })
            .filter(|s| s.tick % 997 != 500)
            .collect();
        let mut uses = Vec::new();
        let steps = n / per_step + 20;
        for j in 0..steps {
            let k = j * per_step;
            let late = if rnd(50) == 0 {
                rnd(4_000_000)
            } else {
                rnd(80_000)
            };
            let step = Stamp {
                seq: j as u32,
                tick: k,
                sim_time_ns: k * 1_000_000,
                sent_ns: 5_000_000_000 + k * 1_000_000 + 600_000 + late,
            };
            let back = rnd(4) + if rnd(30) == 0 { 40 } else { 0 };
            // Now and then a sample stamped after the step's own tick (a
            // late step taking the producer's newest).
            let src = if rnd(25) == 0 {
                k + 1 + rnd(3)
            } else {
                k.saturating_sub(back)
            };
            let src = src.min(n - 1);
            let used = if rnd(40) == 0 {
                Consumed::default()
            } else {
                Consumed {
                    seq: src as u32,
                    tick: src,
                    valid: 1,
                }
            };
            uses.push((step, used));
        }
        (produced, uses)
    }

    /// The figures fed in parts (as windows of simulated time) equal the
    /// whole record's, by the computation that held everything.
    #[test]
    fn the_ages_told_as_they_come_equal_the_whole_records() {
        for (seed, per_step, sps) in [(1, 1, 1.0), (2, 10, 10.0), (3, 1, 0.1), (4, 1, 1.0)] {
            let (produced, uses) = record(seed, per_step, 12_000);
            for on_schedule in [true, false] {
                let whole = link_ages_batch(&produced, &uses, sps, on_schedule);
                assert!(
                    whole.unknown > 0 && whole.after_end > 0 && whole.skipped > 0,
                    "{whole:?}"
                );
                assert_eq!(link_ages(&produced, &uses, sps, on_schedule), whole);
                for window_ms in [7, 300, 2_000] {
                    let mut acc = LinkAcc::new(sps, on_schedule);
                    let (mut p, mut u) = (0, 0);
                    let mut upto = 0;
                    while p < produced.len() || u < uses.len() {
                        upto += window_ms * 1_000_000;
                        let p_end = p + produced[p..]
                            .iter()
                            .take_while(|s| s.sim_time_ns < upto)
                            .count();
                        let u_end = u + uses[u..]
                            .iter()
                            .take_while(|s| s.0.sim_time_ns < upto)
                            .count();
                        acc.feed(
                            &mut produced[p..p_end].iter().copied(),
                            &mut uses[u..u_end].iter().copied(),
                        );
                        (p, u) = (p_end, u_end);
                        assert!(acc.recent.len() <= HELD);
                    }
                    let got = acc.finish();
                    assert_eq!(got, whole, "seed {seed}, {window_ms} ms windows");
                }
            }
        }
    }
}
