//! Per-link sample ages, computed from the recording: the consumption map
//! (`Consumed` in every consumer's messages) names the producer sample each
//! step used, and both samples carry their sender's own clock (`sent_ns`).
//! Same code in every mode (`summary.timing.links`, `rig inspect`).
//!
//! - **age** of the consumed sample at use: consumer stamp − producer stamp
//!   (CLOCK_MONOTONIC; in-process runs stamp nothing, then the simulated
//!   times are used: the age the tick schedule gives the sample);
//! - **age at release**: the same, less the consumer step's own lateness
//!   (how much later than its best step it sent, against its schedule): the
//!   sample's age at the instant the step was due. A host stall that stops
//!   producer and consumer together makes the consumer take the sample from
//!   before it, as on time, but late: its age at use grows by the stall,
//!   its age at release does not (the stall is the misses' to judge). An
//!   external ECU keeps no schedule the rig knows (its `tick` is the sample
//!   it answered): its steps are taken as due when they ran;
//! - **reused**: steps that used a sample again where the rates say a new one
//!   was due (a consumer faster than its producer, the actuator on 100 Hz
//!   commands, holds each one for its period: those steps are not counted);
//! - **skipped**: producer samples no step used where the rates say one
//!   should have (the ECU on 1 kHz sensors uses every 10th by design).

use std::collections::BTreeMap;

use hil_core::msg::Header;
use serde::{Deserialize, Serialize};

use crate::trace::RunTrace;

mod stream;
pub use stream::{link_ages, LinkInputs};

/// The links whose ages are reported, by their `[faults.<link>]` names.
pub const LINKS: [&str; 3] = [
    "sensors_controller",
    "controller_actuator",
    "actuator_plant",
];

/// p50/p99/max of the sample ages on one link [µs].
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct AgeStats {
    pub p50: f64,
    pub p99: f64,
    pub max: f64,
}

/// `summary.timing.links.<link>`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct LinkAges {
    /// Age of the consumed sample when the step took it [µs] (none: no use).
    pub age_us: Option<AgeStats>,
    /// The same, only at each sample's first use (how late it arrived; a
    /// held sample's age grows with the hold).
    pub fresh_age_us: Option<AgeStats>,
    /// Steps that used a sample of this link.
    pub uses: u64,
    /// Steps that used the previous sample again although a new one was due.
    pub reused: u64,
    /// Producer samples that no step used although the rates say one should.
    pub skipped: u64,
    /// Consumed samples the recording does not hold (lost before logging).
    #[serde(default)]
    pub unknown: u64,
    /// Steps that used the producer's last sample after its next one was
    /// due: the consumer running on past the producer's end (the ECU's
    /// cycle after the plant's last tick). Not ages: nothing the run
    /// recorded depends on them.
    #[serde(default)]
    pub after_end: u64,
    /// Simulated time of the consumer step with the oldest fresh sample
    /// (`fresh_age_us.max`) [s]: where to look when it breaks a budget.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fresh_max_at_s: Option<f64>,
    /// Age of each sample at its first use, at the consumer step's
    /// scheduled release [µs]: `fresh_age_us` less the step's own lateness
    /// (what `[test.timing] max_link_age_ms` judges).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fresh_release_age_us: Option<AgeStats>,
    /// Simulated time of the step with the oldest sample at release [s].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fresh_release_max_at_s: Option<f64>,
}

/// `summary.timing.links`: one entry per link of [`LINKS`] (a struct, so
/// `[expect]` bounds can name `timing.links.<link>.age_us.p99`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct LinksBlock {
    pub sensors_controller: Option<LinkAges>,
    pub controller_actuator: Option<LinkAges>,
    pub actuator_plant: Option<LinkAges>,
}

impl LinksBlock {
    pub fn from_map(mut m: BTreeMap<String, LinkAges>) -> Self {
        LinksBlock {
            sensors_controller: m.remove(LINKS[0]),
            controller_actuator: m.remove(LINKS[1]),
            actuator_plant: m.remove(LINKS[2]),
        }
    }
    pub fn to_map(&self) -> BTreeMap<String, LinkAges> {
        [
            (LINKS[0], &self.sensors_controller),
            (LINKS[1], &self.controller_actuator),
            (LINKS[2], &self.actuator_plant),
        ]
        .into_iter()
        .filter_map(|(k, v)| v.clone().map(|v| (k.to_string(), v)))
        .collect()
    }
}

/// What the link ages need of a message's header (32 bytes, where a
/// [`Header`] is 48: an hour's record is read into these, not headers).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Stamp {
    pub seq: u32,
    pub tick: u64,
    /// [ns]
    pub sim_time_ns: u64,
    /// CLOCK_MONOTONIC at send [ns]; 0: not stamped (in-process).
    pub sent_ns: u64,
}

impl From<&Header> for Stamp {
    fn from(h: &Header) -> Self {
        Stamp {
            seq: h.seq,
            tick: h.tick,
            sim_time_ns: h.sim_time_ns,
            sent_ns: h.sent_ns,
        }
    }
}

/// What the tick schedule already gives each link in the event modes [µs]:
/// a command is visible one tick after it was issued, sensors and actuator
/// states in their own tick.
fn schedule_age_us(link: &str, tick_us: f64) -> f64 {
    if link == "controller_actuator" {
        tick_us
    } else {
        0.0
    }
}

/// `rig replay --profile`: the measured fresh-sample ages as `[links.*]`
/// faults an in-process or lockstep run can use (`rig run --mode inprocess
/// <scenario with this section>`): per link a fixed `delay_ms` (the median
/// age beyond what the tick schedule already gives) and a uniform
/// `jitter_ms` up to the p99. The links work in whole ticks, so ages below
/// half a tick round to none: said in the file.
pub fn profile_toml(links: &BTreeMap<String, LinkAges>, tick_s: f64, source: &str) -> String {
    let tick_us = tick_s * 1e6;
    let mut out = format!(
        "# Link profile measured in {source} (rig replay --profile).\n\
         # Per link: delay_ms = median sample age at first use beyond the tick schedule's own,\n\
         # jitter_ms = p99 - median (uniform). Links delay in whole {:.0} us ticks: ages under half\n\
         # a tick round to none. Paste into a scenario (or pass as --set links.<link>.<key>=...).\n",
        tick_us
    );
    for (name, l) in links {
        let Some(a) = l.fresh_age_us else { continue };
        let base = schedule_age_us(name, tick_us);
        let delay_ms = ((a.p50 - base).max(0.0) * 1e-3 * 1e3).round() / 1e3;
        let jitter_ms = (((a.p99 - a.p50).max(0.0)) * 1e-3 * 1e3).round() / 1e3;
        out += &format!(
            "\n# {name}: fresh age p50 {:.0} / p99 {:.0} / max {:.0} us over {} uses; {} reused, {} skipped\n\
             [links.{name}]\ndelay_ms = {delay_ms}\njitter_ms = {jitter_ms}\njitter_dist = \"uniform\"\n",
            a.p50, a.p99, a.max, l.uses, l.reused, l.skipped
        );
    }
    out
}

/// Every link of [`LINKS`] from one run's trace. `controller_period_ticks`:
/// the ECU's period in plant ticks (the plant and the actuator step every
/// tick); `external_ecu`: the ECU is not the rig's (it keeps no schedule
/// the rig knows: its ages are taken at its steps' actual times).
pub fn from_trace(
    trace: &RunTrace,
    controller_period_ticks: u64,
    external_ecu: bool,
) -> BTreeMap<String, LinkAges> {
    let mut inputs = LinkInputs::new(controller_period_ticks, external_ecu);
    inputs.add(trace);
    inputs.ages()
}

/// One line per link for the printed summary and `rig inspect`.
pub fn describe(links: &BTreeMap<String, LinkAges>) -> Vec<String> {
    links
        .iter()
        .map(|(name, l)| match l.age_us {
            Some(a) => format!(
                "{name}: age p50 {:.0} / p99 {:.0} / max {:.0} us, {} uses, {} reused, {} skipped{}",
                a.p50,
                a.p99,
                a.max,
                l.uses,
                l.reused,
                l.skipped,
                if l.unknown > 0 {
                    format!(", {} not in the recording", l.unknown)
                } else {
                    String::new()
                }
            ) + &if l.after_end > 0 {
                format!(", {} after the producer's end", l.after_end)
            } else {
                String::new()
            } + &match (l.fresh_age_us, l.fresh_release_age_us) {
                (Some(f), Some(r)) => format!(
                    "; first use max {:.0} us, {:.0} us at the step's release",
                    f.max, r.max
                ),
                _ => String::new(),
            },
            None => format!("{name}: no sample used"),
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use hil_core::msg::Consumed;

    fn h(seq: u32, tick: u64, sent_ns: u64) -> Stamp {
        Stamp {
            seq,
            tick,
            sim_time_ns: tick * 1_000_000,
            sent_ns,
        }
    }
    fn used(p: &Stamp) -> Consumed {
        Consumed {
            tick: p.tick,
            seq: p.seq,
            valid: 1,
        }
    }

    #[test]
    fn ages_reuses_and_skips_of_a_one_to_one_link() {
        // Producer every 1 ms; the consumer uses 0, 1, 1 (reused), 3 (2 skipped), 4.
        let prod: Vec<Stamp> = (0..5)
            .map(|k| h(k as u32, k, 1_000_000 * (k + 1)))
            .collect();
        let take = [0usize, 1, 1, 3, 4];
        let uses: Vec<(Stamp, Consumed)> = take
            .iter()
            .enumerate()
            .map(|(step, &i)| {
                (
                    h(
                        step as u32,
                        step as u64,
                        1_000_000 * (step as u64 + 1) + 300_000,
                    ),
                    used(&prod[i]),
                )
            })
            .collect();
        let l = link_ages(&prod, &uses, 1.0, true);
        assert_eq!((l.uses, l.reused, l.skipped, l.unknown), (5, 1, 1, 0));
        let a = l.age_us.unwrap();
        // Ages: 300, 300, 1300, 300 (step 3 used sample 3 sent at 4 ms, used at 4.3 ms), 300.
        assert_eq!((a.p50, a.max), (300.0, 1300.0));
    }

    #[test]
    fn a_consumer_running_past_the_producers_end_is_not_an_age() {
        // The plant's last sample (tick 29, sent at 30 ms); the ECU's cycles
        // at ticks 0, 10, 20 use fresh ones 0.4 ms old, and one more cycle
        // 8.6 ms after the plant ended uses the last sample again: not a
        // late sample, the run was over (a realtime run's end).
        let prod: Vec<Stamp> = (0..30)
            .map(|k| h(k as u32, k, 1_000_000 * (k + 1)))
            .collect();
        let mut uses: Vec<(Stamp, Consumed)> = [0usize, 10, 20]
            .iter()
            .enumerate()
            .map(|(c, &k)| {
                (
                    h(c as u32, k as u64, 1_000_000 * (k as u64 + 1) + 400_000),
                    used(&prod[k]),
                )
            })
            .collect();
        uses.push((h(3, 29, 38_600_000), used(&prod[29])));
        let l = link_ages(&prod, &uses, 10.0, true);
        assert_eq!((l.uses, l.after_end), (4, 1));
        let a = l.fresh_age_us.unwrap();
        assert_eq!(a.max, 400.0);
        assert_eq!(l.fresh_max_at_s, Some(0.0), "the first of the equal maxima");
        // Within one producer period of it, the last sample is an ordinary use.
        uses[3].0.sent_ns = 30_700_000;
        let l = link_ages(&prod, &uses, 10.0, true);
        assert_eq!((l.after_end, l.fresh_age_us.unwrap().max), (0, 700.0));
        assert_eq!(l.fresh_max_at_s, Some(0.029));
    }

    #[test]
    fn a_decimating_consumer_is_not_skipping_and_a_holding_one_is_not_reusing() {
        // ECU on 1 kHz sensors: every 10th used, once 11 apart (1 skipped).
        let sensors: Vec<Stamp> = (0..40).map(|k| h(k as u32, k, 0)).collect();
        let uses: Vec<(Stamp, Consumed)> = [0usize, 10, 21, 30]
            .iter()
            .map(|&i| (h(0, i as u64, 0), used(&sensors[i])))
            .collect();
        let l = link_ages(&sensors, &uses, 10.0, true);
        assert_eq!((l.reused, l.skipped), (0, 1));
        assert_eq!(l.age_us.unwrap().max, 0.0, "in-process: simulated age 0");
        // Actuator on 100 Hz commands: each held 10 steps, one held 11 (1 reused).
        let cmds: Vec<Stamp> = (0..3).map(|j| h(j as u32, 10 * j, 0)).collect();
        let mut uses = Vec::new();
        for k in 1..32u64 {
            let j = if k <= 10 {
                0
            } else if k <= 21 {
                1
            } else {
                2
            };
            uses.push((h(k as u32, k, 0), used(&cmds[j])));
        }
        let l = link_ages(&cmds, &uses, 0.1, true);
        assert_eq!((l.uses, l.reused, l.skipped), (31, 1, 0));
        assert_eq!(l.age_us.unwrap().max, 11_000.0, "held 11 ticks");
    }

    /// The actuator → plant link of a realtime run: the actuator sends at
    /// +600 µs of each tick, the plant at +50 µs of the next and uses it
    /// (0.45 ms old). `late`: per plant tick that ran late, by how much
    /// [ns]; `delay`: ticks the link holds each sample back.
    fn plant_uses(late: &[(u64, u64)], delay: u64) -> LinkAges {
        let prod: Vec<Stamp> = (0..20)
            .map(|k| h(k as u32, k, 1_000_000 * k + 600_000))
            .collect();
        let uses: Vec<(Stamp, Consumed)> = (1 + delay..20u64)
            .map(|k| {
                let late_ns = late.iter().find(|l| l.0 == k).map_or(0, |l| l.1);
                let step = h(k as u32, k, 1_000_000 * k + 50_000 + late_ns);
                (step, used(&prod[(k - 1 - delay) as usize]))
            })
            .collect();
        link_ages(&prod, &uses, 1.0, true)
    }

    #[test]
    fn a_stall_that_stops_both_ends_ages_the_use_not_the_sample() {
        let on_time = plant_uses(&[], 0);
        assert_eq!(on_time.fresh_age_us.unwrap().max, 450.0);
        assert_eq!(on_time.fresh_release_age_us.unwrap().max, 450.0);
        // A 2 ms host stall stops plant and actuator together: the plant's
        // tick 5 runs 2 ms late, first, and takes the actuator's tick 4 as
        // on time. 2.45 ms old at use; at the step's release, 0.45 ms (the
        // measured false INVALID with both loops on one vCPU).
        let both = plant_uses(&[(5, 2_000_000)], 0);
        assert_eq!(both.fresh_age_us.unwrap().max, 2450.0);
        assert_eq!(both.fresh_release_age_us.unwrap().max, 450.0);
        assert_eq!(both.fresh_max_at_s, Some(0.005));
        // Samples that arrive 2 ticks late reach steps that ran on time: old
        // both ways.
        let delayed = plant_uses(&[], 2);
        assert_eq!(delayed.fresh_age_us.unwrap().max, 2450.0);
        assert_eq!(delayed.fresh_release_age_us.unwrap().max, 2450.0);
        // An external ECU keeps no schedule the rig knows: a late step's
        // sample is as old as it was at use.
        let prod: Vec<Stamp> = (0..3).map(|k| h(k as u32, k, 1_000_000 * k)).collect();
        let uses = [
            (h(0, 0, 300_000), used(&prod[0])),
            (h(1, 1, 1_000_000 + 2_300_000), used(&prod[1])),
        ];
        let external = link_ages(&prod, &uses, 1.0, false);
        assert_eq!(external.fresh_release_age_us.unwrap().max, 2300.0);
        let scheduled = link_ages(&prod, &uses, 1.0, true);
        assert_eq!(scheduled.fresh_release_age_us.unwrap().max, 300.0);
    }

    #[test]
    fn samples_missing_from_the_recording_are_counted_not_guessed() {
        let prod = [h(0, 0, 5)];
        let ghost = h(7, 7, 5);
        let l = link_ages(&prod, &[(h(0, 8, 9), used(&ghost))], 1.0, true);
        assert_eq!((l.uses, l.unknown), (1, 1));
        assert_eq!(l.age_us, None);
    }
}
