/*
 * A small clutch ECU in C, attached to a running rig over iceoryx2 through
 * the workspace's C client library (bus/include/clutch_hil_client.h).
 *
 *     rig run tip-in --external controller          # prints where connect.json is
 *     examples/c-ecu/build.sh && target/c-ecu/ecu --connect runs/<run>/connect.json
 *
 * Acceleration feedback, the same law as examples/python-ecu/ecu.py (an
 * I-type controller like the rig's `linear`): on a tip-in (torque-demand rate
 * above 200 Nm/s) the clutch-torque limit starts at the torque the clutch
 * transmits and integrates K * (desired - measured wheel acceleration), so the
 * clutch slips instead of winding up the driveshaft; once the acceleration has
 * settled the clamp force ramps back to nominal. It calibrates from the run
 * spec connect.json names (the driveline parameters).
 *
 * It publishes its commands only (a minimal ECU); --with-state also publishes
 * controller/state (for the trace and the metrics that need the ECU's mode).
 * --abi-version / --session make it speak another ABI or session (the rig
 * refuses it: outcome "refused"). Exit codes: 0 done, 1 failure, 2 bad input
 * or a refused rig.
 */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "clutch_hil_client.h"

static const char *NAME = "c-ecu";
static volatile sig_atomic_t stop_signal = 0;

static void on_signal(int sig) {
    (void)sig;
    stop_signal = 1;
}

static clutch_hil_client *client = NULL;

static void fail(int code, const char *what) {
    fprintf(stderr, "%s: %s: %s\n", NAME, what, clutch_hil_last_error());
    clutch_hil_disconnect(client);
    exit(code);
}

static double spec(const char *path) {
    double v = 0.0;
    if (clutch_hil_spec_number(client, path, &v) != CLUTCH_HIL_OK) {
        fail(2, "run spec");
    }
    return v;
}

/* What the ECU derives from the run spec once (see ecu.py: Calibration). */
typedef struct {
    double ratio, wheel_radius_m, wheel_inertia, engine_inertia, locked_inertia;
    double torque_per_n; /* clutch torque capacity per newton of clamp force [Nm/N] */
    double nominal_n;
} calibration;

enum { IDLE = 0, ACTIVE = 1, HANDBACK = 2 };

typedef struct {
    calibration cal;
    double gain; /* [Nm per rad/s^2 per s] */
    int enabled;
    int have_prev;
    double prev_t, prev_speed, prev_demand;
    double wheel_accel, desired, torque_limit, clamp_n;
    double accel_before, demand_before, load_nm, t0, settled_since;
    int settled, mode;
} ecu_state;

static calibration calibrate(void) {
    calibration c;
    char key[64];
    int gear = (int)spec("drive.gear");
    snprintf(key, sizeof key, "params.transmission.gear_ratios.%d", gear - 1);
    c.ratio = spec(key);
    c.wheel_radius_m = spec("params.wheel.radius_m");
    double mass = spec("params.vehicle.mass_kg");
    c.wheel_inertia = 2.0 * spec("params.wheel.inertia_kg_m2") + mass * c.wheel_radius_m * c.wheel_radius_m;
    c.engine_inertia = spec("params.engine.flywheel_inertia_kg_m2");
    double upstream = c.engine_inertia + spec("params.clutch.disc_inertia_kg_m2");
    c.locked_inertia = c.wheel_inertia + spec("params.transmission.inertia_kg_m2") + upstream * c.ratio * c.ratio;
    /* Eq. 36: torque per newton = mu * mean radius * faces (stiction). */
    c.torque_per_n = spec("params.clutch.mu_stick") * spec("params.clutch.radius_m") * spec("params.clutch.faces");
    c.nominal_n = spec("params.clutch.nominal_clamp_force_n");
    return c;
}

static double clampd(double x, double lo, double hi) { return x < lo ? lo : (x > hi ? hi : x); }

static double clamp_for(const ecu_state *e, double torque_nm) {
    return clampd(torque_nm / e->cal.torque_per_n, 500.0, e->cal.nominal_n);
}

static double clutch_torque_for(const ecu_state *e, double wheel_accel) {
    return (e->cal.wheel_inertia * wheel_accel + e->load_nm) / e->cal.ratio;
}

/* One ECU step on a sensor sample; returns the clamp force [N]. */
static double ecu_step(ecu_state *e, const clutch_hil_sensors *s) {
    const calibration *c = &e->cal;
    double t = (double)s->header.sim_time_ns * 1e-9;
    double speed = s->vehicle_speed_mps / c->wheel_radius_m;
    double demand = s->engine_torque_demand_nm, rate = 0.0, prev_demand = demand;
    if (e->have_prev && t > e->prev_t) {
        double dt = t - e->prev_t;
        e->wheel_accel = (speed - e->prev_speed) / dt;
        rate = (demand - e->prev_demand) / dt;
        prev_demand = e->prev_demand;
    }
    e->have_prev = 1;
    e->prev_t = t;
    e->prev_speed = speed;
    e->prev_demand = demand;

    if (e->enabled && e->mode != ACTIVE && fabs(rate) > 200.0) {
        e->mode = ACTIVE;
        e->t0 = t;
        e->settled = 0;
        e->accel_before = e->wheel_accel;
        e->demand_before = prev_demand;
        e->load_nm = c->ratio * prev_demand - c->locked_inertia * e->accel_before;
        e->torque_limit = prev_demand - c->engine_inertia * c->ratio * e->wheel_accel;
    }
    e->desired = e->mode == IDLE ? e->wheel_accel
                                 : e->accel_before + c->ratio * (demand - e->demand_before) / c->locked_inertia;
    double error = e->desired - e->wheel_accel, active_for = t - e->t0;
    if (e->mode == ACTIVE) {
        double band = fmax(0.05 * fabs(e->desired * c->wheel_radius_m), 0.05);
        if (fabs(error * c->wheel_radius_m) < band) {
            if (!e->settled) {
                e->settled = 1;
                e->settled_since = t;
            }
        } else {
            e->settled = 0;
        }
        int settled = e->settled && t - e->settled_since >= 0.3;
        if (active_for >= 2.5 || (active_for >= 0.4 && settled)) {
            e->mode = HANDBACK;
        }
    }
    if (e->mode == IDLE) {
        e->clamp_n = c->nominal_n;
    } else if (e->mode == ACTIVE) {
        double cap = clampd(clutch_torque_for(e, e->desired), 0.0, c->nominal_n * c->torque_per_n);
        e->torque_limit = clampd(e->torque_limit + e->gain * error * 0.01, 0.0, cap);
        e->clamp_n = clamp_for(e, e->torque_limit);
    } else {
        double slip = s->engine_speed_rad_s - c->ratio * s->wheel_speed_rad_s;
        double ramped = fmin(e->clamp_n + 2000.0 * 0.01, c->nominal_n);
        if (fabs(slip) > 3.0) {
            ramped = fmin(ramped, clamp_for(e, clutch_torque_for(e, e->desired) + 8.0));
        }
        e->clamp_n = ramped;
        if (e->clamp_n >= c->nominal_n) {
            e->mode = IDLE;
        }
    }
    return e->clamp_n;
}

typedef struct {
    uint32_t abi_version;
    uint64_t session;
    int with_state;
    uint64_t phase_ns; /* realtime: wake at start + k * period + phase (docs/bus.md, Timing) */
} options;

/* Answer sensor sample s: a command with its header (and optionally the state). */
static void publish_step(ecu_state *e, const options *o, const clutch_hil_sensors *s) {
    double clamp = ecu_step(e, s);
    clutch_hil_clutch_command cmd;
    memset(&cmd, 0, sizeof cmd);
    cmd.header = s->header; /* tick, sim time and plant stamp of the sample answered */
    cmd.header.abi_version = o->abi_version;
    cmd.header.session_id = o->session;
    cmd.clamp_force_cmd_n = clamp;
    cmd.sensors_used.tick = s->header.tick;
    cmd.sensors_used.seq = s->header.seq;
    cmd.sensors_used.valid = 1;
    if (clutch_hil_publish_command(client, &cmd) != CLUTCH_HIL_OK) {
        fail(1, "publishing the command");
    }
    if (o->with_state) {
        clutch_hil_controller_state st;
        memset(&st, 0, sizeof st);
        st.header = cmd.header;
        st.desired_accel_mps2 = e->desired * e->cal.wheel_radius_m;
        st.measured_accel_mps2 = e->wheel_accel * e->cal.wheel_radius_m;
        st.gain = e->mode == ACTIVE ? e->gain : 0.0;
        st.clutch_torque_limit_nm = fmax(e->torque_limit, 0.0);
        st.clamp_force_cmd_n = clamp;
        st.mode = (uint32_t)e->mode;
        st.sensor_tick = s->header.tick;
        if (clutch_hil_publish_state(client, &st) != CLUTCH_HIL_OK) {
            fail(1, "publishing the state");
        }
    }
}

/* Before the first sensor sample: hold the nominal force (tick 0, no sensors_used). */
static void hold(const ecu_state *e, const options *o) {
    clutch_hil_clutch_command cmd;
    memset(&cmd, 0, sizeof cmd);
    cmd.header.abi_version = o->abi_version;
    cmd.header.session_id = o->session;
    cmd.clamp_force_cmd_n = e->cal.nominal_n;
    if (clutch_hil_publish_command(client, &cmd) != CLUTCH_HIL_OK) {
        fail(1, "publishing the hold command");
    }
}

static int by_value(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

static clutch_hil_percentiles percentiles(double *v, size_t n) {
    clutch_hil_percentiles p;
    memset(&p, 0, sizeof p);
    if (n > 0) {
        qsort(v, n, sizeof *v, by_value);
#define Q(f) v[(size_t)llround((double)(n - 1) * (f))]
        p.min = Q(0.0);
        p.p50 = Q(0.5);
        p.p99 = Q(0.99);
        p.p999 = Q(0.999);
        p.max = Q(1.0);
#undef Q
    }
    return p;
}

int main(int argc, char **argv) {
    const char *connect = NULL;
    options o = {CLUTCH_HIL_ABI_VERSION, 0, 0, 300000};
    ecu_state e;
    memset(&e, 0, sizeof e);
    e.gain = 600.0;
    e.enabled = 1;
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i], *v = i + 1 < argc ? argv[i + 1] : NULL;
        if (!strcmp(a, "--connect") && v) {
            connect = v, i++;
        } else if (!strcmp(a, "--gain") && v) {
            e.gain = atof(v), i++;
        } else if (!strcmp(a, "--controller") && v) {
            e.enabled = strcmp(v, "none") != 0, i++;
        } else if (!strcmp(a, "--abi-version") && v) {
            o.abi_version = (uint32_t)strtoul(v, NULL, 10), i++;
        } else if (!strcmp(a, "--session") && v) {
            o.session = strtoull(v, NULL, 10), i++;
        } else if (!strcmp(a, "--phase-us") && v) {
            o.phase_ns = (uint64_t)(atof(v) * 1e3), i++;
        } else if (!strcmp(a, "--with-state")) {
            o.with_state = 1;
        } else {
            fprintf(stderr,
                    "usage: %s --connect CONNECT.json [--gain K] [--controller accel-feedback|none] [--with-state]"
                    " [--phase-us U] [--abi-version N] [--session N]\n",
                    argv[0]);
            return 2;
        }
    }
    if (!connect) {
        fprintf(stderr, "%s: --connect CONNECT.json is required\n", NAME);
        return 2;
    }
    signal(SIGINT, on_signal);
    signal(SIGTERM, on_signal);

    char node[64];
    snprintf(node, sizeof node, "c-ecu-%ld", (long)getpid());
    client = clutch_hil_connect(connect, node);
    if (!client) {
        fprintf(stderr, "%s: %s: %s\n", NAME, connect, clutch_hil_last_error());
        return 2;
    }
    e.cal = calibrate();
    e.clamp_n = e.cal.nominal_n;
    if (o.session == 0) {
        o.session = clutch_hil_session_id(client);
    }
    uint64_t start_ns = 0;
    int r = clutch_hil_wait_start(client, 90.0, &start_ns);
    if (r == 1) {
        fprintf(stderr, "%s: the rig stopped before the start\n", NAME);
        clutch_hil_disconnect(client);
        return 1;
    }
    if (r != CLUTCH_HIL_OK) {
        fail(r == CLUTCH_HIL_E_ABI ? 2 : 1, "waiting for the start");
    }

    const uint64_t period_ns = clutch_hil_controller_period_ns(client);
    const uint64_t every = period_ns / clutch_hil_plant_period_ns(client);
    enum { MAX_CYCLES = 1 << 16 };
    static double exec_us[MAX_CYCLES], late_us[MAX_CYCLES];
    size_t cycles = 0, n_late = 0;
    uint64_t misses = 0, run = 0, max_run = 0;
    clutch_hil_sensors s, latest;
    int have_latest = 0;
    clutch_hil_header last_header;
    memset(&last_header, 0, sizeof last_header);
    last_header.abi_version = o.abi_version;
    last_header.session_id = o.session;

    if (clutch_hil_is_lockstep(client)) {
        for (;;) {
            int w = clutch_hil_wait_tick(client, 0.05);
            if (w < 0) {
                fail(1, "waiting for a tick");
            }
            while ((r = clutch_hil_receive_sensors(client, &s)) == 1) {
                if (s.header.tick % every != 0) {
                    continue;
                }
                uint64_t t0 = clutch_hil_now_ns();
                publish_step(&e, &o, &s);
                if (clutch_hil_notify_done(client, s.header.tick) != CLUTCH_HIL_OK) {
                    fail(1, "notifying controller_done");
                }
                last_header = s.header;
                if (cycles < MAX_CYCLES) {
                    exec_us[cycles] = (double)(clutch_hil_now_ns() - t0) * 1e-3;
                }
                cycles++;
            }
            if (r < 0) {
                fail(1, "receiving sensors");
            }
            if (w == 2 || stop_signal) {
                break;
            }
        }
    } else {
        for (uint64_t k = 0;; k++) {
            uint64_t deadline = start_ns + k * period_ns + o.phase_ns;
            clutch_hil_sleep_until_ns(deadline);
            uint64_t wake = clutch_hil_now_ns();
            if (n_late < MAX_CYCLES) {
                late_us[n_late++] = wake > deadline ? (double)(wake - deadline) * 1e-3 : 0.0;
            }
            if (stop_signal || clutch_hil_stop_requested(client) != 0) {
                break;
            }
            while ((r = clutch_hil_receive_sensors(client, &s)) == 1) {
                latest = s;
                have_latest = 1;
            }
            if (r < 0) {
                fail(1, "receiving sensors");
            }
            if (have_latest) {
                publish_step(&e, &o, &latest);
                last_header = latest.header;
            } else {
                hold(&e, &o); /* no sensor data yet: keeps the actuator's watchdog fed */
            }
            uint64_t end = clutch_hil_now_ns();
            if (cycles < MAX_CYCLES) {
                exec_us[cycles] = (double)(end - wake) * 1e-3;
            }
            cycles++;
            /* A cycle ending after the next deadline is a miss; overdue ones are skipped. */
            uint64_t next = start_ns + (k + 1) * period_ns + o.phase_ns;
            if (end > next) {
                uint64_t overdue = (end - next) / period_ns + 1;
                misses += overdue;
                run += overdue;
                max_run = run > max_run ? run : max_run;
                k += overdue;
            } else {
                run = 0;
            }
        }
    }

    clutch_hil_timing_report rep;
    memset(&rep, 0, sizeof rep);
    rep.header = last_header;
    rep.header.abi_version = o.abi_version;
    rep.header.session_id = o.session;
    rep.process = CLUTCH_HIL_PROCESS_CONTROLLER;
    rep.is_final = 1;
    rep.cycles = cycles;
    rep.deadline_misses = misses;
    rep.max_consecutive_misses = max_run;
    rep.rejected_messages = clutch_hil_rejected(client);
    rep.wake_late_us = percentiles(late_us, n_late);
    rep.exec_us = percentiles(exec_us, cycles < MAX_CYCLES ? cycles : MAX_CYCLES);
    if (clutch_hil_publish_timing_report(client, &rep) != CLUTCH_HIL_OK) {
        fail(1, "publishing the timing report");
    }
    fprintf(stderr, "%s: %zu cycles, %llu deadline misses, %llu rejected sensor samples\n", NAME, cycles,
            (unsigned long long)misses, (unsigned long long)clutch_hil_rejected(client));
    clutch_hil_disconnect(client);
    return 0;
}
