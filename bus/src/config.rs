//! Run-configuration pieces every process reads from the resolved run spec
//! (`run.json`, written by the rig): the per-link fault injection and the
//! timing options. Each process deserialises only the sections it needs.

use serde::{Deserialize, Serialize};

use crate::link::LinkFaults;
use crate::rt::RtKnobs;
use crate::timing::OverrunPolicy;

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
    pub fn validate(&self) -> Result<(), String> {
        for (name, l) in self.iter() {
            l.validate().map_err(|e| format!("links.{name}.{e}"))?;
        }
        Ok(())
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

/// Timing options of a run (`[timing]` in a scenario).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TimingSpec {
    /// SCHED_FIFO priority for every loop process (1..=99).
    pub rt_priority: Option<i32>,
    /// CPU affinity for every loop process.
    pub cpus: Option<Vec<usize>>,
    /// mlockall in every loop process.
    pub mlockall: bool,
    /// Timer slack [ns].
    pub timer_slack_ns: Option<u64>,
    /// Sleep-then-spin tail before each deadline [µs].
    pub spin_us: u64,
    /// Overrun policy: "ignore", "tolerate N", "halt".
    pub overrun: OverrunPolicy,
    /// Start-up grace: misses in the first cycles are counted but never halt.
    pub grace_cycles: u64,
    /// Test hook: the plant's cycle `slow_cycle` busy-waits `slow_cycle_us`
    /// (to prove the overrun policy fires). 0 = off.
    pub slow_cycle: u64,
    pub slow_cycle_us: u64,
}

impl Default for TimingSpec {
    fn default() -> Self {
        TimingSpec { rt_priority: None, cpus: None, mlockall: false, timer_slack_ns: None, spin_us: 0, overrun: OverrunPolicy::Ignore, grace_cycles: 100, slow_cycle: 0, slow_cycle_us: 0 }
    }
}

impl TimingSpec {
    /// The OS knobs as the rt module takes them.
    pub fn knobs(&self) -> RtKnobs {
        RtKnobs {
            rt_priority: self.rt_priority,
            cpus: self.cpus.clone(),
            mlockall: self.mlockall,
            timer_slack_ns: self.timer_slack_ns,
            spin_us: self.spin_us,
        }
    }

    pub fn validate(&self) -> Result<(), String> {
        self.knobs().validate().map_err(|e| format!("timing.{e}"))?;
        if self.slow_cycle_us > 1_000_000 {
            return Err(format!("timing.slow_cycle_us: at most 1000000, got {}", self.slow_cycle_us));
        }
        Ok(())
    }
}
