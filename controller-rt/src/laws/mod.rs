//! The control laws: one type per law behind [`Law`], one file each, and
//! the registry that names them ([`REGISTRY`], [`ControllerKind`]).
//!
//! A law decides the command only while the ECU is active. Everything
//! around it belongs to the ECU (`crate::ecu`) and is the same for every
//! law: sensing, the eq. 41 desired acceleration and the eq. 44 clutch
//! torque for it (both handed to the law in [`Step`]), tip-in/out
//! detection, the activation window, the hand-back, and eq. 36 with the
//! clamp-force limits ([`Calibration::clamp_for_torque`]).
//!
//! Adding a law: a file here with a `pub const LAW: Registered` and one line
//! in `laws!` below (ARCHITECTURE.md, "How to add a controller").

use crate::calibration::Calibration;
use crate::inputs::EcuInputs;
use crate::params::ControllerParams;
use crate::shaper::ZvShaper;
use hil_core::error::FieldError;

/// What the ECU knows at this step, handed to the law.
#[derive(Debug, Clone, Copy)]
pub struct Step<'a> {
    pub inputs: &'a EcuInputs,
    /// Time since the activation [s] (0 at the activation step).
    pub active_for_s: f64,
    /// Wheel acceleration measured from the speed sensor [rad/s²].
    pub wheel_accel_rad_s2: f64,
    /// Eq. 41: the desired wheel acceleration [rad/s²].
    pub desired_wheel_accel_rad_s2: f64,
    /// Desired − measured wheel acceleration [rad/s²].
    pub error_rad_s2: f64,
    /// Eq. 44: the clutch torque that gives the desired acceleration [Nm],
    /// signed (negative in overrun).
    pub predicted_torque_nm: f64,
    /// T_f of eq. 41: the engine torque for the driver's demand at the
    /// measured engine speed (engine map) [Nm].
    pub engine_torque_nm: f64,
    /// T_t, the road load at the wheels (eq. 28) [Nm].
    pub load_torque_nm: f64,
    /// The ZV shaper on the torque demand, this step's demand pushed.
    pub shaper: &'a ZvShaper,
}

/// The clutch command a law sets. It persists from step to step (the ECU
/// owns it: the hand-back ramps on from the law's last clamp force).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Actuation {
    /// Commanded clamp force [N].
    pub clamp_force_n: f64,
    /// Clutch-torque limit the command stands for [Nm] (reported).
    pub clutch_torque_limit_nm: f64,
}

/// What a law reports besides the clutch command.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct LawOutput {
    /// The gain it used this step (0 for a law without one).
    pub gain: f64,
    /// An engine-torque limit [Nm] (the engine-side baseline only).
    pub engine_torque_limit_nm: Option<f64>,
}

/// One control law. Built once when the ECU starts; its methods run in
/// the 100 Hz loop and must not allocate.
pub trait Law: Send + std::fmt::Debug {
    /// Whether a detected transient activates the ECU at all (`none`: no).
    fn activates(&self) -> bool {
        true
    }
    /// A transient was detected at this step: restart. On entry `cmd` holds
    /// the clamp force so far and, as the clutch-torque limit, the torque
    /// the clutch transmits now (engine torque before the change less what
    /// accelerates the flywheel).
    fn activate(&mut self, _cal: &Calibration, _s: &Step, _cmd: &mut Actuation) {}
    /// One ECU step while active: update the command.
    fn act(&mut self, cal: &Calibration, s: &Step, cmd: &mut Actuation) -> LawOutput;
}

/// A registry entry: how `--controller`, `rig list` and the ECU find a law.
#[derive(Debug, Clone, Copy)]
pub struct Registered {
    /// The controller's name (`--controller`, `[controller] name`, summary.json).
    pub name: &'static str,
    /// One line for `rig list`.
    pub describe: &'static str,
    /// Builds the law from the calibration and the `[controller]` options,
    /// once, when the ECU starts (or names the option it cannot take).
    pub build: BuildLaw,
}

/// A law's constructor: from the calibration and the `[controller]` options.
pub type BuildLaw = fn(&Calibration, &ControllerParams) -> Result<Box<dyn Law>, FieldError>;

/// Declares each law's module and lists it in [`REGISTRY`], in order.
macro_rules! laws {
    ($($(#[$attr:meta])* $law:ident),* $(,)?) => {
        $($(#[$attr])* pub mod $law;)*
        /// Every law, in `rig list` order.
        pub const REGISTRY: &[Registered] = &[$($(#[$attr])* $law::LAW),*];
    };
}

// The registry: one line per law.
laws! {
    none,
    rule_based,
    pulse,
    linear,
    gain_scheduled,
    input_shaping,
    engine_shaping,
    // The example of ARCHITECTURE.md's "How to add a controller", built and
    // run by the unit tests only (not in `rig list`).
    #[cfg(test)]
    feed_forward,
}

/// A registered law, by its place in [`REGISTRY`].
#[derive(Clone, Copy, PartialEq, Eq, Hash)]
pub struct ControllerKind(usize);

// The built-in laws the rig's own code names (the paper reproduction, the
// variants), spelled like the enum this type replaced. A new law needs no
// constant: it is found by name.
#[allow(non_upper_case_globals)]
impl ControllerKind {
    pub const None: ControllerKind = ControllerKind::named("none");
    pub const RuleBased: ControllerKind = ControllerKind::named("rule-based");
    pub const Pulse: ControllerKind = ControllerKind::named("pulse");
    pub const Linear: ControllerKind = ControllerKind::named("linear");
    pub const GainScheduled: ControllerKind = ControllerKind::named("gain-scheduled");
    pub const InputShaping: ControllerKind = ControllerKind::named("input-shaping");
    pub const EngineShaping: ControllerKind = ControllerKind::named("engine-shaping");
}

impl ControllerKind {
    /// Every registered law, in registry order.
    pub const ALL: [ControllerKind; REGISTRY.len()] = {
        let mut all = [ControllerKind(0); REGISTRY.len()];
        let mut i = 0;
        while i < all.len() {
            all[i] = ControllerKind(i);
            i += 1;
        }
        all
    };

    /// The registered law of this name; a compile-time error in a constant
    /// if there is none.
    const fn named(name: &str) -> ControllerKind {
        let mut i = 0;
        while i < REGISTRY.len() {
            if same_str(REGISTRY[i].name, name) {
                return ControllerKind(i);
            }
            i += 1;
        }
        panic!("no law of this name in the registry");
    }

    pub fn name(self) -> &'static str {
        self.registered().name
    }
    pub fn describe(self) -> &'static str {
        self.registered().describe
    }
    pub fn parse(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.name() == s)
    }
    pub fn registered(self) -> &'static Registered {
        &REGISTRY[self.0]
    }
}

impl std::fmt::Debug for ControllerKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

const fn same_str(a: &str, b: &str) -> bool {
    let (a, b) = (a.as_bytes(), b.as_bytes());
    if a.len() != b.len() {
        return false;
    }
    let mut i = 0;
    while i < a.len() {
        if a[i] != b[i] {
            return false;
        }
        i += 1;
    }
    true
}

/// Helpers for the laws' unit tests: the default calibration and a step.
#[cfg(test)]
pub(crate) mod testing {
    use super::Step;
    use crate::calibration::Calibration;
    use crate::inputs::EcuInputs;
    use crate::params::ControllerParams;
    use crate::shaper::ZvShaper;
    use driveline::DrivelineParams;

    /// The default car in 2nd gear with `p`, and its shaper (history empty).
    pub fn calibration(p: &ControllerParams) -> (Calibration, ZvShaper) {
        let cal = Calibration::new(p, &DrivelineParams::default(), 2).unwrap();
        let shaper = ZvShaper::new(p, cal.shuffle_wd_rad_s, cal.shuffle_zeta).unwrap();
        (cal, shaper)
    }

    pub const INPUTS: EcuInputs = EcuInputs {
        ecu_time_s: 6.1,
        sample_time_s: 6.1,
        engine_speed_rad_s: 250.0,
        wheel_speed_rad_s: 31.25,
        vehicle_speed_mps: 10.0,
        engine_torque_demand_nm: 90.0,
        engine_torque_nm: 90.0,
        road_gradient_rad: 0.0,
    };

    /// A step `active_for_s` into the transient with this error and
    /// predicted clutch torque (the other signals plausible, unused by
    /// the law under test unless it says so).
    pub fn step(
        shaper: &ZvShaper,
        active_for_s: f64,
        error_rad_s2: f64,
        predicted_torque_nm: f64,
    ) -> Step<'_> {
        Step {
            inputs: &INPUTS,
            active_for_s,
            wheel_accel_rad_s2: 4.0 - error_rad_s2,
            desired_wheel_accel_rad_s2: 4.0,
            error_rad_s2,
            predicted_torque_nm,
            engine_torque_nm: 90.0,
            load_torque_nm: 0.0,
            shaper,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_unique_kebab_case_and_parse_back() {
        for (i, k) in ControllerKind::ALL.into_iter().enumerate() {
            assert_eq!(k, ControllerKind(i));
            assert_eq!(ControllerKind::parse(k.name()), Some(k));
            assert!(
                k.name()
                    .bytes()
                    .all(|b| b.is_ascii_lowercase() || b == b'-'),
                "{k:?}"
            );
            assert!(!k.describe().is_empty(), "{k:?}");
        }
        assert_eq!(ControllerKind::parse("nope"), None);
        assert_eq!(ControllerKind::GainScheduled.name(), "gain-scheduled");
        assert_eq!(format!("{:?}", ControllerKind::RuleBased), "rule-based");
    }

    /// The diff of ARCHITECTURE.md's "How to add a controller" is what the
    /// tree holds: its new file is `feed_forward.rs` line for line, its
    /// registration line is in `laws!` — and that law, registered by that
    /// line alone, is found by name and runs: on a tip-in it commands what
    /// eq. 43 without the pulse commands (pulse with N′ = 0), bit for bit.
    #[test]
    fn the_architecture_example_is_this_tree_and_runs() {
        let root = concat!(env!("CARGO_MANIFEST_DIR"), "/..");
        let doc = std::fs::read_to_string(format!("{root}/ARCHITECTURE.md")).unwrap();
        let section = &doc[doc
            .find("### How to add a controller")
            .expect("the section")..];
        let diff = &section[section.find("```diff\n").expect("a diff block") + 8..];
        let diff = &diff[..diff.find("```").unwrap()];
        let files: Vec<&str> = diff.split("--- ").skip(1).collect();
        assert_eq!(files.len(), 2, "a new file and the registry line");

        // The new file, line for line.
        let (head, body) = files[0].split_once("@@ -0,0 +1,").unwrap();
        assert!(
            head.contains("+++ b/controller-rt/src/laws/feed_forward.rs"),
            "{head}"
        );
        let (count, body) = body.split_once(" @@\n").unwrap();
        let added: Vec<&str> = body.lines().map(|l| l.strip_prefix('+').unwrap()).collect();
        let file = include_str!("feed_forward.rs");
        assert_eq!(added.join("\n") + "\n", file, "ARCHITECTURE.md's new file");
        assert_eq!(count.parse::<usize>().unwrap(), file.lines().count());

        // The registration line, inside `laws!` next to its context.
        let (head, hunk) = files[1].split_once("@@ laws! {\n").unwrap();
        assert!(
            head.contains("+++ b/controller-rt/src/laws/mod.rs"),
            "{head}"
        );
        let src = include_str!("mod.rs");
        let block = &src[src.find("\nlaws! {\n").unwrap()..];
        let block = &block[..block.find("\n}\n").unwrap() + 3];
        let block_lines: Vec<&str> = block.lines().collect();
        let mut plus = 0;
        for line in hunk.lines() {
            let (mark, text) = line.split_at(1);
            assert!(mark == " " || mark == "+", "{line:?}");
            plus += (mark == "+") as usize;
            assert!(block_lines.contains(&text), "{text:?} not in laws!");
        }
        assert_eq!(plus, 1, "one registration line");

        // Registered by that line: found by name, listed, and it runs.
        let kind = ControllerKind::parse(feed_forward::LAW.name).unwrap();
        assert!(ControllerKind::ALL.contains(&kind));
        let plant = driveline::DrivelineParams::default();
        let mut example = crate::Ecu::new(kind, &ControllerParams::default(), &plant, 2).unwrap();
        let no_pulse = ControllerParams {
            pulse_amplitude_n: 0.0,
            ..Default::default()
        };
        let mut pulse = crate::Ecu::new(ControllerKind::Pulse, &no_pulse, &plant, 2).unwrap();
        let mut active = 0;
        for k in 0..400 {
            let t = k as f64 * 0.01;
            let demand = 10.0 + 80.0 * ((t - 0.5) / 0.1).clamp(0.0, 1.0);
            let inp = EcuInputs {
                ecu_time_s: t,
                sample_time_s: t,
                engine_speed_rad_s: 250.0,
                wheel_speed_rad_s: 31.25,
                vehicle_speed_mps: 10.0 + 0.5 * (t - 0.5).max(0.0),
                engine_torque_demand_nm: demand,
                engine_torque_nm: demand,
                road_gradient_rad: 0.0,
            };
            let out = example.step(&inp);
            assert_eq!(out, pulse.step(&inp), "at {t} s");
            active += (out.mode == crate::EcuMode::Active) as usize;
        }
        assert!(active > 40, "active for {active} steps");
    }
}
