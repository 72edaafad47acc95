//! The signal schema, written once: for every bus message, the entities it
//! is logged under and, per signal, its name, unit, kind and accessors.
//!
//! The trace writer (`viewer::trace`), the CSV export, the `.rrd` read-back,
//! `rig inspect` and the plots all read these tables; no other file lists
//! signals, names or units. A signal's series name in the recording and its
//! CSV header is `"{name} [{unit}]"` ([`Signal::series`]).
//!
//! What is not a signal: the [`Header`](crate::msg::Header) (its tick and
//! simulated time are the timelines of every row; seq and stamps are bus
//! bookkeeping), padding, and [`ActuatorState::command_stamp_ns`] (a
//! CLOCK_MONOTONIC stamp for the latency statistics, not exact as f64).
//!
//! Units: SI, spelled as in the code's comments (`m/s²`, `rad/s`, `Nm`);
//! `-` is dimensionless, `0/1` a flag, `µs` timing statistics.

use crate::msg::{
    ActuatorState, ClutchCommand, ControllerState, PlantState, Sensors, TimingReport,
};

/// A count in a nested field (`header.seq`, `sensors_used.tick`); the name
/// is the path with `_` for `.` (`header.` left out).
macro_rules! count_at {
    ($($field:ident).+ : $ty:ty, $name:literal, $unit:literal) => {
        Signal {
            name: $name,
            unit: $unit,
            series: concat!($name, " [", $unit, "]"),
            field: stringify!($($field).+),
            kind: Kind::Count,
            get: |m| m.$($field).+ as f64,
            set: |m, v| m.$($field).+ = v as $ty,
        }
    };
}

/// How a signal's value is stored in its message (all are logged as f64,
/// exact for every integer below 2^53).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// An f64 field.
    Real,
    /// An integer field (a count or an index); written as an integer in CSV.
    Count,
    /// A u32 flag, 0 or 1.
    Flag,
}

/// One signal of message type `T`.
#[derive(Debug)]
pub struct Signal<T: 'static> {
    /// Bare name, e.g. `"vehicle_accel"`.
    pub name: &'static str,
    /// Unit, e.g. `"m/s²"`.
    pub unit: &'static str,
    /// `"{name} [{unit}]"`: the series name in the recording, the CSV header.
    pub series: &'static str,
    /// The message field it reads, e.g. `"vehicle_accel_mps2"`.
    pub field: &'static str,
    pub kind: Kind,
    /// Reads the signal from a message.
    pub get: fn(&T) -> f64,
    /// Writes it back (the `.rrd` read-back; integers are truncated).
    pub set: fn(&mut T, f64),
}

/// One entity of the recording: a path and the signals logged under it, in
/// column order.
#[derive(Debug)]
pub struct Group<T: 'static> {
    /// Entity path, e.g. `/vehicle`.
    pub entity: &'static str,
    pub signals: &'static [Signal<T>],
}

impl<T> Group<T> {
    /// Index of a signal by its bare name or its full series name.
    pub fn index_of(&self, name: &str) -> Option<usize> {
        self.signals
            .iter()
            .position(|s| s.name == name || s.series == name)
    }

    /// The signal called `name` (bare or with unit).
    pub fn signal(&self, name: &str) -> Option<&'static Signal<T>> {
        self.index_of(name).map(|i| &self.signals[i])
    }

    /// Series names in column order.
    pub fn series(&self) -> impl Iterator<Item = &'static str> + '_ {
        self.signals.iter().map(|s| s.series)
    }

    /// Writes the signals of `msg` into `row[..len]`; returns the filled part.
    /// Real-time safe (no allocation).
    pub fn fill<'r>(&self, msg: &T, row: &'r mut [f64; MAX_SIGNALS]) -> &'r [f64] {
        for (cell, s) in row.iter_mut().zip(self.signals) {
            *cell = (s.get)(msg);
        }
        &row[..self.signals.len()]
    }
}

/// A group seen without its message type (blueprints, listings).
pub trait AnyGroup: Sync {
    fn entity(&self) -> &'static str;
    fn series_names(&self) -> Vec<&'static str>;
}

impl<T> AnyGroup for Group<T> {
    fn entity(&self) -> &'static str {
        self.entity
    }
    fn series_names(&self) -> Vec<&'static str> {
        self.series().collect()
    }
}

/// Widest group; sizes stack buffers for [`Group::fill`].
pub const MAX_SIGNALS: usize = 32;

/// `"vehicle_accel [m/s²]"` → `"vehicle_accel"`.
pub fn strip_unit(series_name: &str) -> &str {
    series_name
        .split_once(" [")
        .map_or(series_name, |(bare, _)| bare)
}

macro_rules! real {
    ($($field:ident).+, $name:literal, $unit:literal) => {
        Signal {
            name: $name,
            unit: $unit,
            series: concat!($name, " [", $unit, "]"),
            field: stringify!($($field).+),
            kind: Kind::Real,
            get: |m| m.$($field).+,
            set: |m, v| m.$($field).+ = v,
        }
    };
}

macro_rules! count {
    ($field:ident: $ty:ty, $name:literal, $unit:literal) => {
        Signal {
            name: $name,
            unit: $unit,
            series: concat!($name, " [", $unit, "]"),
            field: stringify!($field),
            kind: Kind::Count,
            get: |m| m.$field as f64,
            set: |m, v| m.$field = v as $ty,
        }
    };
}

macro_rules! flag {
    ($field:ident, $name:literal) => {
        Signal {
            name: $name,
            unit: "0/1",
            series: concat!($name, " [0/1]"),
            field: stringify!($field),
            kind: Kind::Flag,
            get: |m| f64::from(m.$field),
            set: |m, v| m.$field = v as u32,
        }
    };
}

/// [`PlantState`] (the plant's truth, 1 kHz) → `/engine`.
pub const ENGINE: Group<PlantState> = Group {
    entity: "/engine",
    signals: &[
        real!(engine_torque_nm, "engine_torque", "Nm"),
        real!(engine_speed_rad_s, "engine_speed", "rad/s"),
    ],
};

/// [`PlantState`] → `/clutch`.
pub const CLUTCH: Group<PlantState> = Group {
    entity: "/clutch",
    signals: &[
        real!(clutch_disc_speed_rad_s, "clutch_disc_speed", "rad/s"),
        real!(clutch_slip_speed_rad_s, "clutch_slip_speed", "rad/s"),
        real!(clutch_friction_torque_nm, "clutch_friction_torque", "Nm"),
        real!(clutch_capacity_nm, "clutch_capacity", "Nm"),
        real!(clamp_force_n, "clamp_force", "N"),
        flag!(clutch_stuck, "clutch_stuck"),
        real!(clutch_work_j, "clutch_work", "J"),
        real!(clutch_slip_angle_rad, "clutch_slip_angle", "rad"),
    ],
};

/// [`PlantState`] → `/driveline`.
pub const DRIVELINE: Group<PlantState> = Group {
    entity: "/driveline",
    signals: &[
        real!(damper_twist_rad, "damper_twist", "rad"),
        real!(damper_torque_nm, "damper_torque", "Nm"),
        real!(transmission_speed_rad_s, "transmission_speed", "rad/s"),
        real!(shaft_twist_rad, "shaft_twist", "rad"),
        real!(shaft_torque_nm, "shaft_torque", "Nm"),
        flag!(backlash_contact, "backlash_contact"),
    ],
};

/// [`PlantState`] → `/vehicle`.
pub const VEHICLE: Group<PlantState> = Group {
    entity: "/vehicle",
    signals: &[
        real!(wheel_speed_rad_s, "wheel_speed", "rad/s"),
        real!(tire_slip, "tire_slip", "-"),
        real!(tire_force_n, "tire_force", "N"),
        real!(vehicle_speed_mps, "vehicle_speed", "m/s"),
        real!(vehicle_accel_mps2, "vehicle_accel", "m/s²"),
        real!(vehicle_position_m, "vehicle_position", "m"),
    ],
};

/// [`PlantState`] → `/plant`: the loop's own flag (this cycle overran).
pub const PLANT_LOOP: Group<PlantState> = Group {
    entity: "/plant",
    signals: &[flag!(overrun, "overrun")],
};

/// Every group of a [`PlantState`], in column order; each has one row per
/// plant tick.
pub const PLANT: [&Group<PlantState>; 5] = [&ENGINE, &CLUTCH, &DRIVELINE, &VEHICLE, &PLANT_LOOP];

/// [`Sensors`] (what the ECU sees, 1 kHz) → `/sensors`.
pub const SENSORS: Group<Sensors> = Group {
    entity: "/sensors",
    signals: &[
        real!(engine_speed_rad_s, "engine_speed", "rad/s"),
        real!(wheel_speed_rad_s, "wheel_speed", "rad/s"),
        real!(vehicle_speed_mps, "vehicle_speed", "m/s"),
        real!(engine_torque_demand_nm, "engine_torque_demand", "Nm"),
        real!(engine_torque_nm, "engine_torque", "Nm"),
        real!(road_gradient_rad, "road_gradient", "rad"),
        count!(gear: u32, "gear", "-"),
    ],
};

/// [`ActuatorState`] (1 kHz) → `/actuator`.
pub const ACTUATOR: Group<ActuatorState> = Group {
    entity: "/actuator",
    signals: &[
        real!(clamp_force_n, "clamp_force", "N"),
        real!(clamp_force_cmd_n, "clamp_force_cmd", "N"),
        real!(command_age_s, "command_age", "s"),
        flag!(failsafe, "failsafe"),
        flag!(overrun, "overrun"),
    ],
};

/// [`ControllerState`] (the ECU's internals, one row per controller step) →
/// `/controller`.
pub const CONTROLLER: Group<ControllerState> = Group {
    entity: "/controller",
    signals: &[
        real!(desired_accel_mps2, "desired_accel", "m/s²"),
        real!(measured_accel_mps2, "measured_accel", "m/s²"),
        real!(gain, "gain", "Nm/(rad/s²)"),
        real!(clutch_torque_limit_nm, "clutch_torque_limit", "Nm"),
        real!(clamp_force_cmd_n, "clamp_force_cmd", "N"),
        real!(engine_torque_limit_nm, "engine_torque_limit", "Nm"),
        count!(
            mode: u32,
            "mode",
            "0 idle|1 active|2 hand-back|3 hand-back timed out"
        ),
        count!(sensor_tick: u64, "sensor_tick", "-"),
        count!(repeated_samples: u32, "repeated_samples", "-"),
        count!(late_samples: u32, "late_samples", "-"),
        flag!(overrun, "overrun"),
    ],
};

/// [`ClutchCommand`] (what the ECU sent on the bus, 100 Hz) → `/command`.
pub const COMMAND: Group<ClutchCommand> = Group {
    entity: "/command",
    signals: &[
        real!(clamp_force_cmd_n, "clamp_force_cmd", "N"),
        real!(engine_torque_limit_nm, "engine_torque_limit", "Nm"),
        flag!(engine_limit_active, "engine_limit_active"),
    ],
};

/// [`TimingReport`] (about 1 Hz per process) → `/timing/<process>`
/// ([`timing_entity`]).
pub const TIMING: Group<TimingReport> = Group {
    entity: "/timing",
    signals: &[
        count!(cycles: u64, "cycles", "-"),
        count!(deadline_misses: u64, "deadline_misses", "-"),
        count!(max_consecutive_misses: u64, "max_consecutive_misses", "-"),
        count!(rejected_messages: u64, "rejected_messages", "-"),
        count!(send_failures: u64, "send_failures", "-"),
        count!(receive_failures: u64, "receive_failures", "-"),
        count!(cycle_allocations: u64, "cycle_allocations", "-"),
        real!(wake_late_us.min, "wake_late_min", "µs"),
        real!(wake_late_us.p50, "wake_late_p50", "µs"),
        real!(wake_late_us.p99, "wake_late_p99", "µs"),
        real!(wake_late_us.p999, "wake_late_p999", "µs"),
        real!(wake_late_us.max, "wake_late_max", "µs"),
        real!(exec_us.min, "exec_min", "µs"),
        real!(exec_us.p50, "exec_p50", "µs"),
        real!(exec_us.p99, "exec_p99", "µs"),
        real!(exec_us.p999, "exec_p999", "µs"),
        real!(exec_us.max, "exec_max", "µs"),
        real!(period_jitter_us.min, "period_jitter_min", "µs"),
        real!(period_jitter_us.p50, "period_jitter_p50", "µs"),
        real!(period_jitter_us.p99, "period_jitter_p99", "µs"),
        real!(period_jitter_us.p999, "period_jitter_p999", "µs"),
        real!(period_jitter_us.max, "period_jitter_max", "µs"),
        real!(e2e_latency_us.min, "e2e_latency_min", "µs"),
        real!(e2e_latency_us.p50, "e2e_latency_p50", "µs"),
        real!(e2e_latency_us.p99, "e2e_latency_p99", "µs"),
        real!(e2e_latency_us.p999, "e2e_latency_p999", "µs"),
        real!(e2e_latency_us.max, "e2e_latency_max", "µs"),
    ],
};

/// The timelines of a recording, named once: the trace writer writes them,
/// the `.rrd` reader and the blueprint read them, the MDF4 export names its
/// time channels after them.
pub mod timeline {
    use crate::topology::TaskId;

    /// Simulated time of every row (a duration, integer ns: the header's `sim_time_ns`).
    pub const SIM_TIME: &str = "sim_time";
    /// Plant tick of every row (a sequence: the header's `tick`).
    pub const TICK: &str = "tick";

    /// A process's own count of the messages it sent on a topic (`header.seq`).
    pub const fn cycle(process: TaskId) -> &'static str {
        match process {
            TaskId::Plant => "plant_cycle",
            TaskId::Actuator => "actuator_cycle",
            TaskId::Controller => "controller_cycle",
        }
    }

    /// A process's own CLOCK_MONOTONIC stamp (`header.sent_ns`) since the
    /// rig's common start.
    pub const fn clock(process: TaskId) -> &'static str {
        match process {
            TaskId::Plant => "plant_clock",
            TaskId::Actuator => "actuator_clock",
            TaskId::Controller => "controller_clock",
        }
    }

    /// Every timeline a recording can carry.
    pub const ALL: [&str; 8] = [
        SIM_TIME,
        TICK,
        cycle(TaskId::Plant),
        clock(TaskId::Plant),
        cycle(TaskId::Actuator),
        clock(TaskId::Actuator),
        cycle(TaskId::Controller),
        clock(TaskId::Controller),
    ];

    /// Whether `name` is one of [`ALL`].
    pub fn exists(name: &str) -> bool {
        ALL.contains(&name)
    }
}

/// Deadline-miss markers (value 1 per missed cycle) → `/timing/overruns/<process>`
/// ([`overrun_entity`]). Not a message: the logger marks the cycles whose
/// `overrun` flag is set.
pub const OVERRUN_MARKER: &str = "deadline_miss [1]";
/// Prefix of the per-process deadline-miss entities.
pub const OVERRUNS_ENTITY: &str = "/timing/overruns";

/// Entity of a process's timing statistics, e.g. `/timing/plant`.
pub fn timing_entity(process_name: &str) -> String {
    format!("{}/{process_name}", TIMING.entity)
}

/// Entity of a process's deadline-miss markers, e.g. `/timing/overruns/plant`.
pub fn overrun_entity(process_name: &str) -> String {
    format!("{OVERRUNS_ENTITY}/{process_name}")
}

/// Bus bookkeeping, logged beside the signals under `/bus/…`: each
/// sample's sender count (`seq`) and own clock (`sent`, CLOCK_MONOTONIC
/// [ns]; exact as f64 while the machine's uptime is below 104 days), and the
/// consumption map (which producer sample a step used: `*_used_seq`,
/// `*_used_tick`, `*_used_valid`). Not signals of the run: an in-process run
/// stamps no clock. `rig replay` reads them back; the link ages come from them.
pub const PLANT_BUS: Group<PlantState> = Group {
    entity: "/bus/plant",
    signals: &[
        count_at!(header.seq: u32, "seq", "-"),
        count_at!(header.sent_ns: u64, "sent", "ns"),
        count_at!(actuator_used.seq: u32, "actuator_used_seq", "-"),
        count_at!(actuator_used.tick: u64, "actuator_used_tick", "-"),
        count_at!(actuator_used.valid: u32, "actuator_used_valid", "0/1"),
        count_at!(command_used.seq: u32, "command_used_seq", "-"),
        count_at!(command_used.tick: u64, "command_used_tick", "-"),
        count_at!(command_used.valid: u32, "command_used_valid", "0/1"),
    ],
};

/// [`Sensors`] bookkeeping (see [`PLANT_BUS`]).
pub const SENSORS_BUS: Group<Sensors> = Group {
    entity: "/bus/sensors",
    signals: &[
        count_at!(header.seq: u32, "seq", "-"),
        count_at!(header.sent_ns: u64, "sent", "ns"),
    ],
};

/// [`ActuatorState`] bookkeeping (see [`PLANT_BUS`]).
pub const ACTUATOR_BUS: Group<ActuatorState> = Group {
    entity: "/bus/actuator",
    signals: &[
        count_at!(header.seq: u32, "seq", "-"),
        count_at!(header.sent_ns: u64, "sent", "ns"),
        count_at!(sensors_used.seq: u32, "sensors_used_seq", "-"),
        count_at!(sensors_used.tick: u64, "sensors_used_tick", "-"),
        count_at!(sensors_used.valid: u32, "sensors_used_valid", "0/1"),
        count_at!(command_used.seq: u32, "command_used_seq", "-"),
        count_at!(command_used.tick: u64, "command_used_tick", "-"),
        count_at!(command_used.valid: u32, "command_used_valid", "0/1"),
    ],
};

/// [`ClutchCommand`] bookkeeping (see [`PLANT_BUS`]).
pub const COMMAND_BUS: Group<ClutchCommand> = Group {
    entity: "/bus/command",
    signals: &[
        count_at!(header.seq: u32, "seq", "-"),
        count_at!(header.sent_ns: u64, "sent", "ns"),
        count_at!(sensors_used.seq: u32, "sensors_used_seq", "-"),
        count_at!(sensors_used.tick: u64, "sensors_used_tick", "-"),
        count_at!(sensors_used.valid: u32, "sensors_used_valid", "0/1"),
    ],
};

/// [`ControllerState`] bookkeeping (see [`PLANT_BUS`]).
pub const CONTROLLER_BUS: Group<ControllerState> = Group {
    entity: "/bus/controller",
    signals: &[
        count_at!(header.seq: u32, "seq", "-"),
        count_at!(header.sent_ns: u64, "sent", "ns"),
    ],
};

/// Prefix of the bookkeeping entities.
pub const BUS_ENTITY: &str = "/bus";

/// The bookkeeping groups, in documentation order.
pub fn bus_groups() -> [&'static dyn AnyGroup; 5] {
    [
        &PLANT_BUS,
        &SENSORS_BUS,
        &ACTUATOR_BUS,
        &COMMAND_BUS,
        &CONTROLLER_BUS,
    ]
}

/// Every group with a fixed entity path, in documentation order.
pub fn fixed_groups() -> [&'static dyn AnyGroup; 9] {
    [
        &ENGINE,
        &CLUTCH,
        &DRIVELINE,
        &VEHICLE,
        &PLANT_LOOP,
        &SENSORS,
        &ACTUATOR,
        &CONTROLLER,
        &COMMAND,
    ]
}

/// Whether `entity` holds a row per bus message: a signal group of
/// [`fixed_groups`] or its bookkeeping ([`bus_groups`]). The readers that
/// cut a recording into windows of simulated time cut these.
pub fn is_message_entity(entity: &str) -> bool {
    fixed_groups()
        .iter()
        .chain(bus_groups().iter())
        .any(|g| g.entity() == entity)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn message_entities_are_the_groups_and_their_bookkeeping() {
        assert!(is_message_entity("/vehicle") && is_message_entity("/bus/command"));
        assert!(!is_message_entity("/timing/plant") && !is_message_entity("/figures/fig9/vehicle"));
    }

    /// Every signal reads and writes its own field and no other: a copy-paste
    /// slip in a table (two signals on one field, get and set on different
    /// fields) fails here.
    fn check_group<T: Default + Copy>(g: &Group<T>) {
        assert!(g.signals.len() <= MAX_SIGNALS, "{}: too wide", g.entity);
        for (i, s) in g.signals.iter().enumerate() {
            assert_eq!(s.series, format!("{} [{}]", s.name, s.unit));
            assert_eq!(strip_unit(s.series), s.name);
            assert_eq!(
                g.index_of(s.name),
                Some(i),
                "{}: {} not unique",
                g.entity,
                s.name
            );
            let mut m = T::default();
            let value = if s.kind == Kind::Real { 1.25 } else { 1.0 };
            (s.set)(&mut m, value);
            for (j, other) in g.signals.iter().enumerate() {
                let expected = if i == j { value } else { 0.0 };
                assert_eq!(
                    (other.get)(&m),
                    expected,
                    "{}: setting {} changed {}",
                    g.entity,
                    s.name,
                    other.name
                );
            }
        }
    }

    /// Names say which field they read: the field is the name plus a unit
    /// suffix (`vehicle_accel` → `vehicle_accel_mps2`), or for the timing
    /// percentiles `wake_late_us.p50` → `wake_late_p50`. Catches a row whose
    /// name and accessor were swapped.
    fn check_names<T>(g: &Group<T>) {
        for s in g.signals {
            let field = s.field.replace(' ', "");
            let nested = field.trim_start_matches("header.").replace('.', "_");
            let ok = match field.split_once('.') {
                _ if nested == s.name
                    || nested
                        .strip_prefix(s.name)
                        .is_some_and(|rest| rest.starts_with('_')) =>
                {
                    true
                }
                Some((hist, pct)) => s.name == format!("{}_{pct}", hist.trim_end_matches("_us")),
                None => {
                    field == s.name
                        || field
                            .strip_prefix(s.name)
                            .is_some_and(|rest| rest.starts_with('_'))
                }
            };
            assert!(
                ok,
                "{}: signal {} reads field {}",
                g.entity, s.name, s.field
            );
        }
    }

    #[test]
    fn names_match_their_fields() {
        for g in PLANT {
            check_names(g);
        }
        check_names(&SENSORS);
        check_names(&ACTUATOR);
        check_names(&CONTROLLER);
        check_names(&COMMAND);
        check_names(&TIMING);
        check_names(&PLANT_BUS);
        check_names(&SENSORS_BUS);
        check_names(&ACTUATOR_BUS);
        check_names(&COMMAND_BUS);
        check_names(&CONTROLLER_BUS);
    }

    #[test]
    fn every_signal_reads_and_writes_its_own_field() {
        for g in PLANT {
            check_group(g);
        }
        check_group(&SENSORS);
        check_group(&ACTUATOR);
        check_group(&CONTROLLER);
        check_group(&COMMAND);
        check_group(&TIMING);
        check_group(&PLANT_BUS);
        check_group(&SENSORS_BUS);
        check_group(&ACTUATOR_BUS);
        check_group(&COMMAND_BUS);
        check_group(&CONTROLLER_BUS);
    }

    #[test]
    fn plant_groups_cover_distinct_fields() {
        // Across the plant's entities, too, no field is logged twice.
        let mut m = PlantState::default();
        let all = || {
            PLANT
                .iter()
                .flat_map(|g| g.signals.iter().map(move |s| (g.entity, s)))
        };
        for (k, (_, s)) in all().enumerate() {
            (s.set)(&mut m, 1.0 + k as f64);
        }
        for (k, (entity, s)) in all().enumerate() {
            assert_eq!((s.get)(&m), 1.0 + k as f64, "{entity}: {}", s.name);
        }
        let names: Vec<_> = PLANT.iter().flat_map(|g| g.series()).collect();
        let mut unique = names.clone();
        unique.sort_unstable();
        unique.dedup();
        assert_eq!(names.len(), unique.len(), "a plant series is logged twice");
    }

    #[test]
    fn fill_writes_one_cell_per_signal() {
        let m = ActuatorState {
            clamp_force_n: 2500.0,
            failsafe: 1,
            ..Default::default()
        };
        let mut row = [f64::NAN; MAX_SIGNALS];
        let cells = ACTUATOR.fill(&m, &mut row);
        assert_eq!(cells, &[2500.0, 0.0, 0.0, 1.0, 0.0]);
        assert_eq!(
            ACTUATOR.signal("clamp_force [N]").unwrap().name,
            "clamp_force"
        );
    }
}
