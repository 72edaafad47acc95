//! The driver's event of a run (the tip-in or tip-out the paper's figures
//! are about) and the time window the figures open on.
//!
//! The event is found in the recording, not taken from a scenario: the first
//! sample at which the engine-torque demand the ECU sees (`/sensors`
//! `engine_torque_demand`) has moved by [`EVENT_FRACTION`] of its largest
//! excursion from its first value. A run whose demand never moves has no
//! event (its figures show the whole run). The PNG figures of `rig` use the
//! same rule ([`event_time_ns`]).

/// Share of the demand's largest excursion that marks the event.
pub const EVENT_FRACTION: f64 = 0.05;
/// The figures open this long before the event [ns] …
pub const WINDOW_BEFORE_NS: i64 = 1_000_000_000;
/// … to this long after it [ns].
pub const WINDOW_AFTER_NS: i64 = 2_000_000_000;

/// Finds the event while the samples stream in, without keeping them: it
/// keeps the samples that set a new largest excursion (the first sample past
/// any threshold is one of them), which are few for a step or a ramp.
#[derive(Debug, Clone, Default)]
pub struct EventDetector {
    first: Option<f64>,
    /// `(time [ns], excursion)`, excursion strictly increasing.
    records: Vec<(i64, f64)>,
}

impl EventDetector {
    pub fn new() -> Self {
        Self::default()
    }

    /// One sample of the demand at `t_ns`; non-finite values are skipped.
    pub fn push(&mut self, t_ns: i64, demand: f64) {
        if !demand.is_finite() {
            return;
        }
        let first = *self.first.get_or_insert(demand);
        let excursion = (demand - first).abs();
        let largest = self.records.last().map_or(0.0, |r| r.1);
        if excursion > largest {
            self.records.push((t_ns, excursion));
        }
    }

    /// Time of the event [ns], if the demand ever moved.
    pub fn event_ns(&self) -> Option<i64> {
        let span = self.records.last()?.1;
        if span <= 1e-9 {
            return None;
        }
        self.records
            .iter()
            .find(|r| r.1 >= EVENT_FRACTION * span)
            .map(|r| r.0)
    }
}

/// Time of the event [ns] in `(time [ns], demand)` samples in time order.
pub fn event_time_ns(samples: impl IntoIterator<Item = (i64, f64)>) -> Option<i64> {
    let mut d = EventDetector::new();
    for (t, v) in samples {
        d.push(t, v);
    }
    d.event_ns()
}

/// The window the figures open on: [`WINDOW_BEFORE_NS`] before the event to
/// [`WINDOW_AFTER_NS`] after it, not before the start of the run.
pub fn event_window_ns(event_ns: i64) -> (i64, i64) {
    (
        (event_ns - WINDOW_BEFORE_NS).max(0),
        event_ns + WINDOW_AFTER_NS,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ramp(t_ns: i64) -> f64 {
        // 20 Nm, then a 0.5 s ramp to 120 Nm from 6 s.
        let t = t_ns as f64 / 1e9;
        20.0 + 100.0 * ((t - 6.0) / 0.5).clamp(0.0, 1.0)
    }

    #[test]
    fn the_event_is_where_the_demand_passes_five_percent_of_its_excursion() {
        let samples: Vec<(i64, f64)> = (0..10_000)
            .map(|k| (k * 1_000_000, ramp(k * 1_000_000)))
            .collect();
        // 5 % of 100 Nm = 5 Nm, reached 25 ms into the ramp.
        assert_eq!(event_time_ns(samples.iter().copied()), Some(6_025_000_000));
        // The same as the first sample past the threshold, found the slow way.
        let slow = samples
            .iter()
            .find(|s| (s.1 - 20.0).abs() >= 5.0)
            .map(|s| s.0);
        assert_eq!(event_time_ns(samples), slow);
        assert_eq!(
            event_window_ns(6_025_000_000),
            (5_025_000_000, 8_025_000_000)
        );
    }

    #[test]
    fn a_flat_demand_has_no_event_and_a_window_starts_at_zero() {
        assert_eq!(event_time_ns((0..100).map(|k| (k, 50.0))), None);
        assert_eq!(event_time_ns([(0, f64::NAN)]), None);
        assert_eq!(event_window_ns(300_000_000).0, 0);
    }

    #[test]
    fn a_tip_out_is_found_as_well_as_a_tip_in() {
        let down = (0..1000).map(|k| (k * 10_000_000, if k < 400 { 150.0 } else { 10.0 }));
        assert_eq!(event_time_ns(down), Some(4_000_000_000));
    }
}
