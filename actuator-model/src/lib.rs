//! actuator-model (library): the clutch clamp-force actuator.
//!
//! Command → dead time → saturation [0, N_max] → rate limit → first-order lag
//! → clamp force. A full stroke 0 ↔ N_0 takes `stroke_time_s` (0.1 s, paper
//! §3.7) to within 2 %: the rate limit is derived from that and the lag.
//! Holds the last command when commands stop; after `watchdog_timeout_s`
//! without a command it goes to its fail-safe: full engagement (N_0) at the
//! rate limit, flagged, until a fresh command arrives.
//!
//! Pure: no I/O, no clocks (time is passed in), no allocation after `new`.

/// `run.json` as the actuator process reads it: its own section, the
/// driveline parameters (nominal clamp force, plant tick) and the ECU period
/// (the tick schedule); `Timing` is the transport's timing section
/// (`hil_bus::config::TimingSpec`).
pub type ActuatorRun<Timing> = hil_core::run_file::RunFile<
    hil_core::run_file::IgnoredAny,
    driveline::DrivelineParams,
    hil_core::run_file::EcuPeriod,
    ActuatorParams,
    Timing,
>;

use hil_core::error::FieldError;
use serde::{Deserialize, Serialize};

/// Band within which a stroke counts as complete.
pub const STROKE_BAND: f64 = 0.02;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ActuatorParams {
    /// Time of a full 0 ↔ N_0 stroke, to within 2 % [s].
    pub stroke_time_s: f64,
    /// First-order lag time constant [s].
    pub lag_time_constant_s: f64,
    /// Upper saturation N_max [N].
    pub max_clamp_force_n: f64,
    /// Pure dead time on the command [s] (multiple of the tick).
    pub dead_time_s: f64,
    /// Fail-safe after this long without a command [s] (3 controller periods).
    pub watchdog_timeout_s: f64,
    /// Actuator tick [s].
    pub tick_s: f64,
}

impl Default for ActuatorParams {
    fn default() -> Self {
        ActuatorParams {
            stroke_time_s: 0.1,
            lag_time_constant_s: 0.01,
            max_clamp_force_n: 4000.0,
            dead_time_s: 0.0,
            watchdog_timeout_s: 0.03,
            tick_s: hil_core::run_file::PLANT_PERIOD_NS as f64 * 1e-9,
        }
    }
}

/// Longest supported dead time, in ticks.
pub const MAX_DEAD_TICKS: usize = 1000;

impl ActuatorParams {
    /// Reject impossible values, naming the key (`actuator.<field>`).
    pub fn validate(&self, nominal_clamp_force_n: f64) -> Result<(), FieldError> {
        let pos = |k: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(FieldError::new(
                    format!("actuator.{k}"),
                    format!("must be a finite number > 0, got {v}"),
                ))
            }
        };
        pos("stroke_time_s", self.stroke_time_s)?;
        pos("lag_time_constant_s", self.lag_time_constant_s)?;
        pos("max_clamp_force_n", self.max_clamp_force_n)?;
        pos("watchdog_timeout_s", self.watchdog_timeout_s)?;
        pos("tick_s", self.tick_s)?;
        if !(self.dead_time_s.is_finite() && self.dead_time_s >= 0.0) {
            return Err(FieldError::new(
                "actuator.dead_time_s",
                format!("must be >= 0, got {}", self.dead_time_s),
            ));
        }
        if self.dead_time_s / self.tick_s > MAX_DEAD_TICKS as f64 {
            return Err(FieldError::new(
                "actuator.dead_time_s",
                format!(
                    "at most {} s, got {}",
                    MAX_DEAD_TICKS as f64 * self.tick_s,
                    self.dead_time_s
                ),
            ));
        }
        if self.lag_time_constant_s * 4.0 >= self.stroke_time_s {
            return Err(FieldError::new(
                "actuator.lag_time_constant_s",
                format!(
                    "must be under a quarter of stroke_time_s ({} s), got {}",
                    self.stroke_time_s, self.lag_time_constant_s
                ),
            ));
        }
        if self.max_clamp_force_n < nominal_clamp_force_n {
            return Err(FieldError::new(
                "actuator.max_clamp_force_n",
                format!(
                    "must be >= the nominal clamp force {nominal_clamp_force_n} N, got {}",
                    self.max_clamp_force_n
                ),
            ));
        }
        Ok(())
    }

    /// Rate limit [N/s] such that a full stroke of `nominal` takes stroke_time_s.
    pub fn rate_limit_n_per_s(&self, nominal: f64) -> f64 {
        // Ramp of length T_r through the lag τ: the lag trails by τ(1−e^{−T_r/τ})
        // of ramp time at the end, then decays; solve T_r + settle = stroke.
        let tau = self.lag_time_constant_s;
        let total = |ramp: f64| {
            let trail = tau * (1.0 - (-ramp / tau).exp()) / ramp; // fraction of stroke
            let settle = if trail > STROKE_BAND {
                tau * (trail / STROKE_BAND).ln()
            } else {
                0.0
            };
            ramp + settle
        };
        let (mut lo, mut hi) = (1e-6, self.stroke_time_s);
        for _ in 0..100 {
            let mid = 0.5 * (lo + hi);
            if total(mid) < self.stroke_time_s {
                lo = mid
            } else {
                hi = mid
            }
        }
        nominal / (0.5 * (lo + hi))
    }
}

/// Is the command older than the watchdog timeout? Pure function of time.
pub fn watchdog_expired(now_s: f64, last_command_s: Option<f64>, timeout_s: f64) -> bool {
    match last_command_s {
        Some(t) => now_s - t > timeout_s + 1e-9,
        // Never commanded: the actuator starts engaged and waits for a first
        // command for one timeout after start.
        None => now_s > timeout_s + 1e-9,
    }
}

/// Actuator output of one tick.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ActuatorOutput {
    pub clamp_force_n: f64,
    /// Command in effect (after dead time and saturation, or fail-safe) [N].
    pub clamp_force_cmd_n: f64,
    pub command_age_s: f64,
    pub failsafe: bool,
}

/// The actuator.
#[derive(Debug, Clone)]
pub struct ClutchActuator {
    params: ActuatorParams,
    nominal_n: f64,
    rate_n_per_s: f64,
    lag_alpha: f64,
    /// Ring buffer of commands for the dead time (fixed size).
    delay: Vec<f64>,
    delay_head: usize,
    /// Latest command received (before dead time) [N].
    last_command_n: f64,
    last_command_s: Option<f64>,
    /// Time of the first step: before any command, the watchdog counts from
    /// here (a process that joins a realtime run late must not fail safe at once).
    first_step_s: Option<f64>,
    ramp_n: f64,
    force_n: f64,
    failsafe: bool,
}

impl ClutchActuator {
    /// Start fully engaged at `initial_force_n` (normally N_0).
    pub fn new(
        params: &ActuatorParams,
        nominal_clamp_force_n: f64,
        initial_force_n: f64,
    ) -> Result<Self, FieldError> {
        params.validate(nominal_clamp_force_n)?;
        let dead_ticks = (params.dead_time_s / params.tick_s).round() as usize;
        let init = initial_force_n.clamp(0.0, params.max_clamp_force_n);
        Ok(ClutchActuator {
            rate_n_per_s: params.rate_limit_n_per_s(nominal_clamp_force_n),
            lag_alpha: 1.0 - (-params.tick_s / params.lag_time_constant_s).exp(),
            delay: vec![init; dead_ticks + 1],
            delay_head: 0,
            last_command_n: init,
            last_command_s: None,
            first_step_s: None,
            ramp_n: init,
            force_n: init,
            failsafe: false,
            nominal_n: nominal_clamp_force_n,
            params: params.clone(),
        })
    }

    pub fn params(&self) -> &ActuatorParams {
        &self.params
    }
    pub fn rate_limit_n_per_s(&self) -> f64 {
        self.rate_n_per_s
    }
    pub fn clamp_force_n(&self) -> f64 {
        self.force_n
    }

    /// A command arrived (at time `now_s`). Non-finite commands are ignored.
    pub fn command(&mut self, clamp_force_cmd_n: f64, now_s: f64) {
        if clamp_force_cmd_n.is_finite() {
            self.last_command_n = clamp_force_cmd_n;
            self.last_command_s = Some(now_s);
        }
    }

    /// Advance one tick ending at `now_s`. Allocation-free.
    pub fn step(&mut self, now_s: f64) -> ActuatorOutput {
        let started = *self.first_step_s.get_or_insert(now_s);
        let expired = watchdog_expired(
            now_s,
            self.last_command_s.or(Some(started)),
            self.params.watchdog_timeout_s,
        );
        // Expiry means the controller is gone (or never came).
        self.failsafe = expired;
        // Dead time: the command issued `dead_ticks` ago takes effect now.
        let n = self.delay.len();
        self.delay[self.delay_head] = self.last_command_n;
        let delayed = self.delay[(self.delay_head + 1) % n];
        self.delay_head = (self.delay_head + 1) % n;
        let target = if self.failsafe {
            self.nominal_n
        } else {
            delayed.clamp(0.0, self.params.max_clamp_force_n)
        };
        let max_step = self.rate_n_per_s * self.params.tick_s;
        self.ramp_n += (target - self.ramp_n).clamp(-max_step, max_step);
        self.force_n += self.lag_alpha * (self.ramp_n - self.force_n);
        ActuatorOutput {
            clamp_force_n: self.force_n,
            clamp_force_cmd_n: target,
            command_age_s: self.last_command_s.map_or(now_s, |t| now_s - t),
            failsafe: self.failsafe,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Time for a step command from `from` to `to` to get within 2 % of the stroke.
    fn stroke_time(from: f64, to: f64) -> f64 {
        let p = ActuatorParams::default();
        let mut a = ClutchActuator::new(&p, 4000.0, from).unwrap();
        for k in 0..1000 {
            let t = k as f64 * p.tick_s;
            a.command(to, t);
            let out = a.step(t + p.tick_s);
            if (out.clamp_force_n - to).abs() <= STROKE_BAND * 4000.0 {
                return t + p.tick_s;
            }
        }
        panic!("never arrived");
    }

    #[test]
    fn full_release_and_engagement_take_0_1_s() {
        let release = stroke_time(4000.0, 0.0);
        let engage = stroke_time(0.0, 4000.0);
        println!("full release {release:.3} s, full engagement {engage:.3} s");
        assert!((release - 0.1).abs() <= 0.005, "{release}");
        assert!((engage - 0.1).abs() <= 0.005, "{engage}");
    }

    #[test]
    fn saturates_and_holds_last_command() {
        let p = ActuatorParams::default();
        let mut a = ClutchActuator::new(&p, 4000.0, 2000.0).unwrap();
        a.command(9000.0, 0.0);
        let mut out = ActuatorOutput::default();
        for k in 1..=200 {
            if k % 10 == 0 {
                a.command(9000.0, k as f64 * 1e-3)
            }
            out = a.step(k as f64 * 1e-3);
        }
        assert!(out.clamp_force_n <= 4000.0 + 1e-9 && out.clamp_force_n > 3990.0);
        // Commands at 100 Hz stop; within the watchdog window the last is held.
        let mut a = ClutchActuator::new(&p, 4000.0, 4000.0).unwrap();
        a.command(1500.0, 0.0);
        for k in 1..=25 {
            out = a.step(k as f64 * 1e-3);
        }
        assert!(!out.failsafe);
        assert_eq!(out.clamp_force_cmd_n, 1500.0);
    }

    #[test]
    fn failsafe_engages_after_timeout_and_recovers_on_command() {
        let p = ActuatorParams::default();
        let mut a = ClutchActuator::new(&p, 4000.0, 4000.0).unwrap();
        let mut t = 0.0;
        // Controller commands 1000 N at 100 Hz for 0.3 s, then dies.
        let mut k = 0;
        while t < 0.3 {
            k += 1;
            t = k as f64 * 1e-3;
            if k % 10 == 0 {
                a.command(1000.0, t)
            }
            a.step(t);
        }
        let died = 0.3;
        let mut failsafe_at = None;
        let mut engaged_at = None;
        while t < 1.0 {
            k += 1;
            t = k as f64 * 1e-3;
            let out = a.step(t);
            if out.failsafe && failsafe_at.is_none() {
                failsafe_at = Some(t)
            }
            if out.clamp_force_n >= 0.98 * 4000.0 && engaged_at.is_none() {
                engaged_at = Some(t)
            }
        }
        let fs = failsafe_at.expect("failsafe");
        let eng = engaged_at.expect("engaged");
        println!(
            "failsafe after {:.3} s, engaged (98 %) {:.3} s after death",
            fs - died,
            eng - died
        );
        assert!(
            fs - died > p.watchdog_timeout_s - 1e-3 && fs - died <= p.watchdog_timeout_s + 2e-3
        );
        assert!(eng - died <= p.watchdog_timeout_s + p.stroke_time_s + 2e-3);
        // A fresh command leaves the fail-safe.
        a.command(2000.0, t);
        let out = a.step(t + 1e-3);
        assert!(!out.failsafe);
        assert_eq!(out.clamp_force_cmd_n, 2000.0);
    }

    #[test]
    fn watchdog_is_a_pure_function_of_time() {
        assert!(!watchdog_expired(1.02, Some(1.0), 0.03));
        assert!(!watchdog_expired(1.03, Some(1.0), 0.03));
        assert!(watchdog_expired(1.031, Some(1.0), 0.03));
        assert!(!watchdog_expired(0.01, None, 0.03));
    }

    #[test]
    fn watchdog_counts_from_the_first_step_before_any_command() {
        // An actuator joining a realtime run at t = 5 s is not failed safe at once.
        let p = ActuatorParams::default();
        let mut a = ClutchActuator::new(&p, 4000.0, 4000.0).unwrap();
        assert!(!a.step(5.000).failsafe);
        assert!(!a.step(5.030).failsafe);
        assert!(a.step(5.031).failsafe);
    }

    #[test]
    fn dead_time_delays_the_command_by_whole_ticks() {
        let p = ActuatorParams {
            dead_time_s: 0.005,
            ..Default::default()
        };
        let mut a = ClutchActuator::new(&p, 4000.0, 4000.0).unwrap();
        a.command(0.0, 0.0);
        let cmds: Vec<f64> = (1..=8)
            .map(|k| a.step(k as f64 * 1e-3).clamp_force_cmd_n)
            .collect();
        assert_eq!(&cmds[..5], &[4000.0; 5]);
        assert_eq!(cmds[5], 0.0);
    }

    #[test]
    fn bad_params_name_the_field() {
        let p = ActuatorParams {
            stroke_time_s: -1.0,
            ..Default::default()
        };
        assert!(p
            .validate(4000.0)
            .unwrap_err()
            .key
            .starts_with("actuator.stroke_time_s"));
        let p = ActuatorParams {
            max_clamp_force_n: 100.0,
            ..Default::default()
        };
        assert!(p
            .validate(4000.0)
            .unwrap_err()
            .key
            .starts_with("actuator.max_clamp_force_n"));
    }
}

/// The actuator as a task speaking the bus's message types (used by the
/// actuator-model process and the rig's in-process loop alike).
pub mod task {
    use super::{ActuatorParams, ClutchActuator};
    use hil_core::msg::{ActuatorState, ClutchCommand, Consumed, Header};
    use hil_core::schedule::{ActuatorIn, Task};
    use hil_core::topology::TaskId;

    pub struct ActuatorTask {
        actuator: ClutchActuator,
        tick_ns: u64,
        command_stamp_ns: u64,
        /// The command in effect (consumption map).
        command_used: Consumed,
    }

    impl ActuatorTask {
        pub fn new(
            params: &ActuatorParams,
            nominal_clamp_force_n: f64,
        ) -> Result<Self, hil_core::error::FieldError> {
            Ok(ActuatorTask {
                actuator: ClutchActuator::new(
                    params,
                    nominal_clamp_force_n,
                    nominal_clamp_force_n,
                )?,
                tick_ns: hil_core::run_file::tick_ns(params.tick_s),
                command_stamp_ns: 0,
                command_used: Consumed::default(),
            })
        }

        /// A command was delivered at plant tick `tick`.
        pub fn on_command(&mut self, cmd: &ClutchCommand, tick: u64) {
            self.actuator
                .command(cmd.clamp_force_cmd_n, (tick * self.tick_ns) as f64 * 1e-9);
            self.command_stamp_ns = cmd.header.plant_stamp_ns;
            self.command_used = Consumed::of(&cmd.header);
        }

        /// Step at the actuator's own tick `tick` (in plant ticks), stamped
        /// `sent_ns`; `sensors` is the newest sensor header seen (the force
        /// carries the plant stamp it answers and names that sample in
        /// `sensors_used`; `None` before the first).
        pub fn step_at(
            &mut self,
            tick: u64,
            sensors: Option<&Header>,
            session_id: u64,
            sent_ns: u64,
        ) -> ActuatorState {
            let sim_time_ns = tick * self.tick_ns;
            let out = self.actuator.step(sim_time_ns as f64 * 1e-9);
            ActuatorState {
                header: Header {
                    session_id,
                    tick,
                    sim_time_ns,
                    plant_stamp_ns: sensors.map_or(0, |h| h.plant_stamp_ns),
                    sent_ns,
                    ..Default::default()
                },
                clamp_force_n: out.clamp_force_n,
                clamp_force_cmd_n: out.clamp_force_cmd_n,
                command_age_s: out.command_age_s,
                command_stamp_ns: self.command_stamp_ns,
                failsafe: out.failsafe as u32,
                overrun: 0,
                sensors_used: sensors.map(Consumed::of).unwrap_or_default(),
                command_used: self.command_used,
            }
        }
    }

    impl Task for ActuatorTask {
        type Sample = ();
        type Inputs = ActuatorIn;
        type Outputs = ActuatorState;
        const KIND: TaskId = TaskId::Actuator;

        fn sample(&mut self, _tick: u64, _stamp_ns: u64) {}

        /// Steps at its own tick `tick` (not the plant tick of the sensor
        /// sample it saw: in realtime the two differ).
        fn step(&mut self, tick: u64, inputs: &ActuatorIn, stamp_ns: u64) -> ActuatorState {
            if let Some(d) = inputs.command {
                self.on_command(&d.value, tick);
            }
            let sensors = (inputs.sensors_seen).then_some(&inputs.sensors);
            self.step_at(tick, sensors, inputs.sensors.session_id, stamp_ns)
        }
    }
}
