/*
 * clutch_hil_client.h - a small C client of the clutch-hil bus for an ECU
 * written in C or C++ (iceoryx2's own C binding for 0.10 is not published).
 *
 * The library is built by cargo from this workspace (crate bus/client):
 *     cargo build --release -p clutch-hil-client
 *     cc -std=c11 -I bus/include my_ecu.c target/release/libclutch_hil_client.a \
 *        -lpthread -ldl -lm -lrt -o my_ecu
 * (or link target/release/libclutch_hil_client.so). examples/c-ecu/ is a
 * whole ECU on it; docs/bus.md is the protocol it follows for you:
 *
 *     c = clutch_hil_connect("runs/<run>/connect.json", "my-ecu");
 *     clutch_hil_wait_start(c, 60.0, &start_ns);          session handshake
 *     realtime: every period, clutch_hil_sleep_until_ns(start_ns + k * period),
 *               drain clutch_hil_receive_sensors, clutch_hil_publish_command
 *     lockstep: clutch_hil_wait_tick, drain the sensors, for a sample with
 *               tick % (period / plant period) == 0 publish its command and
 *               clutch_hil_notify_done(c, tick)
 *     until clutch_hil_stop_requested (or wait_tick returns 2), then a final
 *     timing report and clutch_hil_disconnect.
 *
 * Every function returning int returns CLUTCH_HIL_OK (0), a count or flag
 * (>= 0, as documented), or a negative CLUTCH_HIL_E_*; clutch_hil_last_error
 * then says why, on one line. A client is used by one thread at a time.
 */
#ifndef CLUTCH_HIL_CLIENT_H
#define CLUTCH_HIL_CLIENT_H

#include <stdint.h>

#include "clutch_hil_bus.h"

#ifdef __cplusplus
extern "C" {
#endif

#define CLUTCH_HIL_OK 0
#define CLUTCH_HIL_E_CONNECT_JSON (-1) /* connect.json or the run spec it names: missing or malformed */
#define CLUTCH_HIL_E_ABI (-2)          /* the rig speaks another bus ABI version, or a payload type differs */
#define CLUTCH_HIL_E_BUS (-3)          /* iceoryx2 refused a node, service or port */
#define CLUTCH_HIL_E_TIMEOUT (-4)      /* nothing within the timeout */
#define CLUTCH_HIL_E_ARG (-5)          /* a null pointer, an unknown key, not a lockstep run */
#define CLUTCH_HIL_E_SEND (-6)         /* a send failed */

typedef struct clutch_hil_client clutch_hil_client;

/* Why the last call on this thread failed ("" if none); valid until the next call. */
const char *clutch_hil_last_error(void);

/* Attach to the run connect_json describes, as iceoryx2 node node_name
 * (shown in summary.json external[].node). NULL on failure. */
clutch_hil_client *clutch_hil_connect(const char *connect_json, const char *node_name);
void clutch_hil_disconnect(clutch_hil_client *c);

uint64_t clutch_hil_session_id(const clutch_hil_client *c);           /* copy into every header */
uint64_t clutch_hil_controller_period_ns(const clutch_hil_client *c); /* the ECU period */
uint64_t clutch_hil_plant_period_ns(const clutch_hil_client *c);      /* the plant tick */
int clutch_hil_is_lockstep(const clutch_hil_client *c);               /* 1 lockstep, 0 realtime */
const char *clutch_hil_mode(const clutch_hil_client *c);              /* "realtime" | "lockstep" */
uint32_t clutch_hil_abi_version(void);                                /* CLUTCH_HIL_ABI_VERSION */

/* A number of the run spec by dotted path (arrays by index), e.g.
 * "params.clutch.mu_stick", "drive.gear", "params.transmission.gear_ratios.1". */
int clutch_hil_spec_number(const clutch_hil_client *c, const char *path, double *out);

/* Session handshake: the announcement (a rig of another ABI version is
 * refused: CLUTCH_HIL_E_ABI), then the start time (CLOCK_MONOTONIC of tick 0).
 * Returns 0, 1 if the rig stopped before the start, or an error. */
int clutch_hil_wait_start(clutch_hil_client *c, double timeout_s, uint64_t *start_mono_ns);

/* 1 once the rig has sent stop, else 0. */
int clutch_hil_stop_requested(clutch_hil_client *c);

/* The next valid sensor sample: 1 (written to *out) or 0 (none pending).
 * Samples of another session or ABI, or invalid, are skipped and counted. */
int clutch_hil_receive_sensors(clutch_hil_client *c, clutch_hil_sensors *out);
uint64_t clutch_hil_rejected(const clutch_hil_client *c);

/* Publish. The library sets header.seq (its own count on that topic) and
 * header.sent_ns (now); every other field is yours: a command copies the
 * header of the sensor sample it answers and names it in sensors_used. */
int clutch_hil_publish_command(clutch_hil_client *c, const clutch_hil_clutch_command *msg);
int clutch_hil_publish_state(clutch_hil_client *c, const clutch_hil_controller_state *msg);           /* optional */
int clutch_hil_publish_timing_report(clutch_hil_client *c, const clutch_hil_timing_report *msg);      /* optional */

/* Lockstep: wait on lockstep/controller_tick. 1 woken (read the sensors),
 * 2 the run is over (event 251 or stop), 0 timeout. */
int clutch_hil_wait_tick(clutch_hil_client *c, double timeout_s);
/* Lockstep: the command for plant tick `tick` is published (controller_done, id tick % 250). */
int clutch_hil_notify_done(clutch_hil_client *c, uint64_t tick);

uint64_t clutch_hil_now_ns(void);                     /* CLOCK_MONOTONIC [ns] */
void clutch_hil_sleep_until_ns(uint64_t deadline_ns); /* absolute sleep */

#ifdef __cplusplus
}
#endif

#endif /* CLUTCH_HIL_CLIENT_H */
