//! The `[test]` table: how `rig test` runs a scenario (mode, fault
//! injection, timing budget), validated.

use serde::Deserialize;

use crate::assess::validity::TimingBudget;
use crate::spec::{Mode, SpecError};

/// The `[test]` table: how `rig test` runs the scenario.
#[derive(Debug, Clone, PartialEq, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TestOptions {
    /// realtime (default), lockstep or inprocess.
    #[serde(default)]
    pub mode: Option<String>,
    /// PROCESS@T_S, as `rig run --kill`.
    #[serde(default)]
    pub kill: Option<String>,
    #[serde(default)]
    pub restart_after: Option<f64>,
    /// continue (default) or halt.
    #[serde(default)]
    pub on_death: Option<String>,
    /// `[test.timing]`: the timing a realtime run must keep to be valid
    /// (absent: the defaults from the rates, [`crate::assess::validity`]).
    #[serde(default)]
    pub timing: Option<TimingBudget>,
}

impl TestOptions {
    pub fn parse(file: &str, table: Option<&toml::Table>) -> Result<TestOptions, SpecError> {
        let err = |key: &str, reason: String| SpecError {
            file: file.to_string(),
            key: format!("test.{key}"),
            reason,
        };
        let Some(table) = table else {
            return Ok(TestOptions::default());
        };
        let o: TestOptions = plant_rt::params::deserialize_named(toml::Value::Table(table.clone()))
            .map_err(|e| err(&e.key, e.reason))?;
        if let Some(m) = &o.mode {
            m.parse::<Mode>().map_err(|e| err("mode", e))?;
        }
        if let Some(k) = &o.kill {
            let ok = k.split_once('@').is_some_and(|(who, at)| {
                crate::summary::Process::parse(who)
                    .is_some_and(|p| p != crate::summary::Process::Rig)
                    && at.parse::<f64>().is_ok_and(|t| t.is_finite() && t >= 0.0)
            });
            if !ok {
                return Err(err("kill", format!("expected PROCESS@T_S (plant, actuator, controller or viewer; T_S >= 0), got \"{k}\"")));
            }
            if o.mode.as_deref() == Some("inprocess") {
                return Err(err(
                    "kill",
                    "needs mode realtime or lockstep (inprocess runs no processes)".into(),
                ));
            }
        }
        if let Some(r) = o.restart_after {
            if o.kill.is_none() {
                return Err(err("restart_after", "needs test.kill".into()));
            }
            if !(r.is_finite() && r >= 0.0) {
                return Err(err(
                    "restart_after",
                    format!("must be a finite number of seconds >= 0, got {r}"),
                ));
            }
        }
        if let Some(b) = &o.timing {
            b.validate(file)?;
        }
        if let Some(d) = &o.on_death {
            if !matches!(d.as_str(), "continue" | "halt") {
                return Err(err(
                    "on_death",
                    format!("expected continue or halt, got \"{d}\""),
                ));
            }
        }
        Ok(o)
    }

    /// The scenario's own mode (realtime if it names none).
    pub fn mode(&self) -> Mode {
        self.mode
            .as_deref()
            .and_then(parse_mode)
            .unwrap_or(Mode::Realtime)
    }

    /// Whether the test can run in `mode` (fault injection needs processes).
    pub fn runs_in(&self, mode: Mode) -> Result<(), String> {
        if self.kill.is_some() && mode == Mode::Inprocess {
            return Err("--kill needs realtime or lockstep (inprocess runs no processes)".into());
        }
        Ok(())
    }
}

/// A mode name (`[test] mode`, `summary.json` `mode`) by [`Mode`]'s one parser.
pub fn parse_mode(s: &str) -> Option<Mode> {
    s.parse().ok()
}
