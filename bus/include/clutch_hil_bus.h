/*
 * clutch_hil_bus.h - the clutch-hil bus ABI for C and C++ peers (an external
 * ECU or actuator). Written by hand from bus/core/src/msg.rs and checked against it
 * field by field (size, alignment, every offset) by bus/tests/abi.rs, which
 * compiles this header with the system C compiler.
 *
 * Every payload is a fixed-size, naturally aligned struct (no implicit
 * padding: the _pad fields are explicit and must be 0). Units are
 * SI and in the field names. Services, rates, QoS and the session handshake:
 * docs/bus.md.
 *
 * iceoryx2 compares the type name, size and alignment of a service's payload
 * when a port opens it: declare the CLUTCH_HIL_TYPE_NAME_* strings below as
 * the payload type name (user header: none, type name "()", size 0, align 1).
 */
#ifndef CLUTCH_HIL_BUS_H
#define CLUTCH_HIL_BUS_H

#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/* Bump on any change of layout, units or meaning; receivers reject others. */
#define CLUTCH_HIL_ABI_VERSION 2u

#define CLUTCH_HIL_TYPE_NAME_HEADER "clutch_hil::Header"
#define CLUTCH_HIL_TYPE_NAME_SENSORS "clutch_hil::Sensors"
#define CLUTCH_HIL_TYPE_NAME_PLANT_STATE "clutch_hil::PlantState"
#define CLUTCH_HIL_TYPE_NAME_CLUTCH_COMMAND "clutch_hil::ClutchCommand"
#define CLUTCH_HIL_TYPE_NAME_CONTROLLER_STATE "clutch_hil::ControllerState"
#define CLUTCH_HIL_TYPE_NAME_ACTUATOR_STATE "clutch_hil::ActuatorState"
#define CLUTCH_HIL_TYPE_NAME_TIMING_REPORT "clutch_hil::TimingReport"
#define CLUTCH_HIL_TYPE_NAME_RIG_CONTROL "clutch_hil::RigControl"

/* Process ids in clutch_hil_timing_report.process. */
#define CLUTCH_HIL_PROCESS_PLANT 0u
#define CLUTCH_HIL_PROCESS_ACTUATOR 1u
#define CLUTCH_HIL_PROCESS_CONTROLLER 2u

/* Lockstep event ids: a tick k is announced as k % 250. */
#define CLUTCH_HIL_TICK_EVENT_ID_MODULUS 250u
#define CLUTCH_HIL_EVENT_ID_STOP 251u

/* Common header of every payload except clutch_hil_rig_control. */
typedef struct clutch_hil_header {
    uint32_t abi_version;    /* CLUTCH_HIL_ABI_VERSION */
    uint32_t seq;            /* sender's own message count on this topic (0, 1, 2, ...); 0 allowed */
    uint64_t session_id;     /* the rig session (from rig/control); others are rejected */
    uint64_t tick;           /* the sender's tick [1 ms plant ticks]: plant its own count, actuator its own cycle x period, ECU the sensor tick it answered */
    uint64_t sim_time_ns;    /* simulated time of that sample [ns] */
    uint64_t plant_stamp_ns; /* CLOCK_MONOTONIC when the plant published that sample [ns] */
    uint64_t sent_ns;        /* CLOCK_MONOTONIC when this message was published [ns] */
} clutch_hil_header;

/* One entry of the consumption map: the producer sample a step used, by its
 * header's seq and tick. An external sender may leave it all 0 (valid = 0). */
typedef struct clutch_hil_consumed {
    uint64_t tick;  /* the producer sample's header.tick */
    uint32_t seq;   /* the producer sample's header.seq */
    uint32_t valid; /* 1: a sample is in use; 0: none (tick, seq 0) */
} clutch_hil_consumed;

/* plant/sensors, 1 kHz: what an ECU can see. */
typedef struct clutch_hil_sensors {
    clutch_hil_header header;
    double engine_speed_rad_s;      /* engine (flywheel) speed [rad/s] */
    double wheel_speed_rad_s;       /* driven-wheel speed [rad/s] */
    double vehicle_speed_mps;       /* from the undriven wheels [m/s] */
    double engine_torque_demand_nm; /* driver's demand [Nm] */
    double engine_torque_nm;        /* delivered engine torque (estimate) [Nm] */
    double road_gradient_rad;       /* [rad] */
    uint32_t gear;                  /* 1..5 */
    uint32_t _pad;
} clutch_hil_sensors;

/* plant/state, 1 kHz: full plant truth, for logging only. */
typedef struct clutch_hil_plant_state {
    clutch_hil_header header;
    double engine_torque_nm;
    double engine_speed_rad_s;
    double clutch_disc_speed_rad_s;
    double clutch_slip_speed_rad_s;
    double clutch_friction_torque_nm;
    double clutch_capacity_nm;
    double clamp_force_n;
    double damper_twist_rad;
    double damper_torque_nm;
    double transmission_speed_rad_s;
    double shaft_twist_rad;
    double shaft_torque_nm;
    double wheel_speed_rad_s;
    double tire_slip;
    double tire_force_n;
    double vehicle_speed_mps;
    double vehicle_accel_mps2;
    double vehicle_position_m;
    double clutch_work_j;
    double clutch_slip_angle_rad;
    uint32_t clutch_stuck;     /* 1 while the clutch sticks */
    uint32_t backlash_contact; /* 1 while the backlash is in contact */
    uint32_t overrun;          /* 1 if the previous plant cycle missed its deadline */
    uint32_t _pad;
    clutch_hil_consumed actuator_used; /* actuator sample whose clamp force applies over this tick */
    clutch_hil_consumed command_used;  /* ECU command whose engine-torque limit applies */
} clutch_hil_plant_state;

/* controller/command, every ECU period (10 ms default): the ECU's output. */
typedef struct clutch_hil_clutch_command {
    clutch_hil_header header;      /* copy of the sensor sample's header, sent_ns = now */
    double clamp_force_cmd_n;      /* demanded clamp force [N], 0..1e6 */
    double engine_torque_limit_nm; /* only applied when engine_limit_active == 1 */
    uint32_t engine_limit_active;  /* 0 or 1 */
    uint32_t _pad;
    clutch_hil_consumed sensors_used; /* the sensor sample this step used (valid 0: hold command) */
} clutch_hil_clutch_command;

/* controller/state, every ECU period: controller internals, for logging. */
typedef struct clutch_hil_controller_state {
    clutch_hil_header header;
    double desired_accel_mps2;
    double measured_accel_mps2;
    double gain;                   /* [Nm per rad/s^2] */
    double clutch_torque_limit_nm;
    double clamp_force_cmd_n;
    double engine_torque_limit_nm;
    uint32_t mode;                 /* 0 idle, 1 active, 2 handing back, 3 hand-back timed out */
    uint32_t overrun;
    uint64_t sensor_tick;          /* plant tick of the sensor sample this step used */
    uint32_t repeated_samples;     /* samples seen again (same stamp) so far */
    uint32_t late_samples;         /* samples more than 1.5 ECU periods after the previous, so far */
} clutch_hil_controller_state;

/* actuator/state, 1 kHz: the plant applies clamp_force_n. */
typedef struct clutch_hil_actuator_state {
    clutch_hil_header header;
    double clamp_force_n;      /* actual clamp force [N] */
    double clamp_force_cmd_n;  /* last command received [N] */
    double command_age_s;      /* age of that command [s] */
    uint64_t command_stamp_ns; /* plant stamp behind the command in effect [ns] (0: none) */
    uint32_t failsafe;         /* 1 while in watchdog fail-safe */
    uint32_t overrun;
    clutch_hil_consumed sensors_used; /* newest sensor sample seen at this step */
    clutch_hil_consumed command_used; /* ECU command in effect at this step */
} clutch_hil_actuator_state;

/* min/p50/p99/p99.9/max of one histogram [us]. */
typedef struct clutch_hil_percentiles {
    double min;
    double p50;
    double p99;
    double p999;
    double max;
} clutch_hil_percentiles;

/* timing/report, about 1 Hz and once more at the end (is_final = 1). */
typedef struct clutch_hil_timing_report {
    clutch_hil_header header;
    uint32_t process;  /* CLUTCH_HIL_PROCESS_* */
    uint32_t is_final; /* 0 or 1 */
    uint64_t cycles;
    uint64_t deadline_misses;
    uint64_t max_consecutive_misses;
    uint64_t rejected_messages;
    uint64_t send_failures;
    uint64_t receive_failures;
    uint64_t cycle_allocations;
    clutch_hil_percentiles wake_late_us;
    clutch_hil_percentiles exec_us;
    clutch_hil_percentiles period_jitter_us;
    clutch_hil_percentiles e2e_latency_us;
} clutch_hil_timing_report;

/* rig/control, on change: session announcement, start time, stop. */
typedef struct clutch_hil_rig_control {
    uint64_t session_id;
    uint64_t start_mono_ns; /* CLOCK_MONOTONIC tick-0 time [ns]; 0 = not started yet */
    uint32_t stop;          /* 1: stop now */
    uint32_t abi_version;   /* CLUTCH_HIL_ABI_VERSION */
} clutch_hil_rig_control;

#ifdef __cplusplus
}
#endif

#endif /* CLUTCH_HIL_BUS_H */
