//! Named variants: a registered law with some options set, each a
//! deviation from the paper compared side by side with the law as written.

use crate::laws::ControllerKind;

/// A named controller variant: a paper controller with some options set.
/// Listed by `rig list`, usable wherever a controller name is.
#[derive(Debug, Clone, Copy)]
pub struct Variant {
    pub name: &'static str,
    pub kind: ControllerKind,
    /// `[controller]` keys and TOML values it sets (unless the scenario or
    /// `--set` sets them).
    pub sets: &'static [(&'static str, &'static str)],
    pub describe: &'static str,
}

/// Deviations from the paper, each a named variant so it can be compared
/// side by side with the controller as written.
pub const VARIANTS: [Variant; 6] = [
    Variant {
        name: "linear-capped",
        kind: ControllerKind::Linear,
        sets: &[("predictive_cap", "true")],
        describe:
            "I-type capped at the predicted clutch torque for the desired acceleration (3.1-3.2)",
    },
    Variant {
        name: "gain-scheduled-capped",
        kind: ControllerKind::GainScheduled,
        sets: &[("predictive_cap", "true")],
        describe: "eq. 51 on the capped I-type",
    },
    Variant {
        name: "gain-scheduled-cap-scaled",
        kind: ControllerKind::GainScheduled,
        sets: &[("predictive_cap", "true"), ("schedule_scales_cap", "true")],
        describe: "beyond the paper: eq. 51, the predictive cap grown by K(t)/K(0) after the hold",
    },
    Variant {
        name: "pulse-one-period",
        kind: ControllerKind::Pulse,
        sets: &[("pulse_periods", "1.0")],
        describe: "beyond the paper: one pulse period, then N_ave",
    },
    Variant {
        name: "rule-based-centred",
        kind: ControllerKind::RuleBased,
        sets: &[("rule_band", "\"centred\"")],
        describe: "rule-based band centred on the eq. 36 force (not below it)",
    },
    Variant {
        name: "gain-scheduled-slip-mu",
        kind: ControllerKind::GainScheduled,
        sets: &[("eq36_mu", "\"slip\"")],
        describe: "eq. 51 with eq. 36 on mu_slip instead of mu_stick",
    },
];

/// A controller name: a [`ControllerKind`] or a [`Variant`].
pub fn resolve_controller(
    name: &str,
) -> Option<(ControllerKind, &'static [(&'static str, &'static str)])> {
    if let Some(k) = ControllerKind::parse(name) {
        return Some((k, &[]));
    }
    VARIANTS
        .iter()
        .find(|v| v.name == name)
        .map(|v| (v.kind, v.sets))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::ControllerParams;

    #[test]
    fn variants_name_real_options() {
        for v in VARIANTS {
            let (kind, sets) = resolve_controller(v.name).unwrap();
            assert_eq!(kind, v.kind);
            let fields = serde_json::to_value(ControllerParams::default()).unwrap();
            for (key, _) in sets {
                assert!(
                    fields.get(key).is_some(),
                    "{}: unknown option {key}",
                    v.name
                );
            }
            assert!(
                ControllerKind::parse(v.name).is_none(),
                "{}: a variant and a law of the same name",
                v.name
            );
        }
        assert!(resolve_controller("nope").is_none());
    }
}
