//! The recorded signals an assessment reads, and the run's events found in
//! them. Built from a `.rrd` read back ([`Recorded::from_trace`]), or
//! directly (tests, synthetic recordings): the evaluation never sees where
//! the data came from.

use std::collections::BTreeMap;

use super::expr::{Anchor, SignalRef};

/// One signal's samples: time [s] (sorted) and value, in the schema unit.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Samples {
    pub t_s: Vec<f64>,
    pub v: Vec<f64>,
}

impl Samples {
    /// The index of the sample in force at `t` (the newest at or before it).
    pub fn at(&self, t: f64) -> Option<usize> {
        let i = self.t_s.partition_point(|&x| x <= t + 1e-12);
        i.checked_sub(1)
    }

    /// Median sample interval [s] (0 with fewer than two samples).
    pub fn interval_s(&self) -> f64 {
        if self.t_s.len() < 2 {
            return 0.0;
        }
        let mut d: Vec<f64> = self.t_s.windows(2).map(|w| w[1] - w[0]).collect();
        d.sort_by(f64::total_cmp);
        d[d.len() / 2]
    }

    /// How far in simulated time the recording holds this signal: its last
    /// sample plus one interval (the last sample holds until the next one
    /// was due).
    pub fn reach_s(&self) -> f64 {
        self.t_s
            .last()
            .map_or(f64::NEG_INFINITY, |t| t + self.interval_s())
    }
}

/// A run's recorded signals by `entity/name`, and its nominal length.
#[derive(Debug, Clone, Default)]
pub struct Recorded {
    pub signals: BTreeMap<String, Samples>,
    /// The scenario's `duration_s`: where the run should have ended.
    pub duration_s: f64,
}

fn key(entity: &str, name: &str) -> String {
    format!("{entity}/{name}")
}

impl Recorded {
    /// Every signal of a recording (entities of the schema's fixed groups,
    /// series by bare name).
    pub fn from_trace(t: &viewer::rrd::Trace, duration_s: f64) -> Recorded {
        let mut signals = BTreeMap::new();
        for s in super::expr::all_signals() {
            if let Some((ns, v)) = t.series(s.entity, s.name) {
                signals.insert(
                    key(s.entity, s.name),
                    Samples {
                        t_s: ns.iter().map(|&n| n as f64 * 1e-9).collect(),
                        v: v.to_vec(),
                    },
                );
            }
        }
        Recorded {
            signals,
            duration_s,
        }
    }

    /// The same signals straight from an in-memory run (an in-process
    /// run, no `.rrd` written): what a search over many runs evaluates.
    /// Each sample on its header's `sim_time_ns`, as the trace writer logs it.
    pub fn from_run(run: &crate::trace::RunTrace, duration_s: f64) -> Recorded {
        use hil_core::signals;
        let mut r = Recorded {
            signals: BTreeMap::new(),
            duration_s,
        };
        for g in signals::PLANT {
            r.add_group(g, &run.plant);
        }
        r.add_group(&signals::SENSORS, &run.sensors);
        r.add_group(&signals::ACTUATOR, &run.actuator);
        r.add_group(&signals::CONTROLLER, &run.controller);
        r.add_group(&signals::COMMAND, &run.command);
        r
    }

    fn add_group<T: hil_core::msg::HasHeader>(
        &mut self,
        g: &hil_core::signals::Group<T>,
        msgs: &[T],
    ) {
        if msgs.is_empty() {
            return;
        }
        let t_s: Vec<f64> = msgs
            .iter()
            .map(|m| m.header().sim_time_ns as f64 * 1e-9)
            .collect();
        for s in g.signals {
            self.insert(
                g.entity,
                s.name,
                Samples {
                    t_s: t_s.clone(),
                    v: msgs.iter().map(|m| (s.get)(m)).collect(),
                },
            );
        }
    }

    pub fn insert(&mut self, entity: &str, name: &str, samples: Samples) {
        self.signals.insert(key(entity, name), samples);
    }

    pub fn get(&self, s: &SignalRef) -> Option<&Samples> {
        self.signals.get(&key(s.entity, s.name))
    }

    fn named(&self, entity: &str, name: &str) -> Option<&Samples> {
        self.signals.get(&key(entity, name))
    }

    /// How far the run got: the plant's reach (its 1 kHz truth), else the
    /// furthest of any signal.
    pub fn reach_s(&self) -> f64 {
        match self.named("/vehicle", "vehicle_accel") {
            Some(s) => s.reach_s(),
            None => self
                .signals
                .values()
                .map(Samples::reach_s)
                .fold(f64::NEG_INFINITY, f64::max),
        }
    }

    /// Whether the recording covers the whole run.
    pub fn complete(&self) -> bool {
        self.reach_s() >= self.duration_s - 1e-9
    }

    /// The time of an anchor in this run, or why it has none.
    pub fn anchor(&self, a: Anchor) -> Result<f64, String> {
        match a {
            Anchor::Start => Ok(0.0),
            Anchor::End => Ok(self.duration_s),
            Anchor::Event => self.event(),
            Anchor::Activation => {
                let mode = self
                    .named("/controller", "mode")
                    .ok_or("no /controller/mode in the recording (no ECU state)")?;
                mode.v
                    .iter()
                    .position(|&m| m >= 1.0)
                    .map(|i| mode.t_s[i])
                    .ok_or_else(|| "the ECU never left idle".to_string())
            }
            Anchor::Lockup => {
                let event = self.event()?;
                let stuck = self
                    .named("/clutch", "clutch_stuck")
                    .ok_or("no /clutch/clutch_stuck in the recording")?;
                if !self.complete() {
                    return Err(format!(
                        "the run ended at {:.3} s of {} s: whether the clutch stays stuck is unknown",
                        self.reach_s(),
                        self.duration_s
                    ));
                }
                if stuck.v.last() != Some(&1.0) {
                    return Err("the clutch was slipping at the end of the run".into());
                }
                let from = stuck.t_s.partition_point(|&t| t < event);
                Ok(
                    match (from..stuck.v.len()).rev().find(|&i| stuck.v[i] != 1.0) {
                        Some(i) => stuck.t_s[(i + 1).min(stuck.v.len() - 1)],
                        None => event,
                    },
                )
            }
        }
    }

    /// The torque step: the sample before the torque demand first differs
    /// from its initial value by more than 0.5 Nm (as `metrics.event_time_s`).
    fn event(&self) -> Result<f64, String> {
        let d = self
            .named("/sensors", "engine_torque_demand")
            .ok_or("no /sensors/engine_torque_demand in the recording")?;
        let d0 = *d.v.first().ok_or("no torque-demand samples")?;
        d.v.iter()
            .position(|x| (x - d0).abs() > 0.5)
            .map(|i| d.t_s[i.saturating_sub(1)])
            .ok_or_else(|| "the torque demand never steps in the recording".into())
    }
}
