#!/usr/bin/env python3
"""A small clutch ECU in Python, attached to a running rig over iceoryx2.

    rig run tip-in --external controller          # prints where connect.json is
    python3 ecu.py --connect runs/<run>/connect.json

Acceleration feedback (an I-type controller like the rig's `linear`): on a
tip-in (torque-demand rate above 200 Nm/s) the clutch-torque limit starts at
the torque the clutch transmits and integrates K * (desired - measured wheel
acceleration); the clutch slips instead of winding up the driveshaft, which
damps the shuffle. The desired acceleration is the locked driveline's
response to the new demand; the measured one is differentiated from the
undriven wheels' speed on the samples' own time stamps. When the
acceleration has settled the clamp force ramps back to nominal.

Everything it needs comes from connect.json (iceoryx2 root and prefix,
session, service settings) and the run spec it names (the driveline
parameters to calibrate from). Speaks the bus ABI of clutch_hil_bus.py.
Exit codes: 0 done, 1 a failure, 2 bad input or a refused rig (ABI).
"""

import argparse
import ctypes
import json
import math
import os
import signal
import sys
import time

import iceoryx2 as iox

import clutch_hil_bus as bus

NAME = "python-ecu"

stop_requested = False


def on_signal(_signum, _frame):
    global stop_requested
    stop_requested = True


def fail(code, msg):
    print(f"{NAME}: {msg}", file=sys.stderr, flush=True)
    sys.exit(code)


def now_ns():
    return time.clock_gettime_ns(time.CLOCK_MONOTONIC)


class Calibration:
    """What the ECU derives from the run spec once, at start."""

    def __init__(self, spec):
        p = spec["params"]
        gear = spec["drive"]["gear"]
        self.ratio = p["transmission"]["gear_ratios"][gear - 1]
        self.wheel_radius_m = p["wheel"]["radius_m"]
        mass = p["vehicle"]["mass_kg"]
        # Wheel-side inertia I_c = 2 I_w + m r^2, and the whole locked chain
        # seen at the wheels (engine, disc and gearbox through the ratio).
        self.wheel_inertia = 2.0 * p["wheel"]["inertia_kg_m2"] + mass * self.wheel_radius_m**2
        self.engine_inertia = p["engine"]["flywheel_inertia_kg_m2"]
        upstream = self.engine_inertia + p["clutch"]["disc_inertia_kg_m2"]
        self.locked_inertia = self.wheel_inertia + p["transmission"]["inertia_kg_m2"] + upstream * self.ratio**2
        # Eq. 36: torque per newton of clamp force (stiction, all faces).
        self.torque_per_n = p["clutch"]["mu_stick"] * p["clutch"]["radius_m"] * p["clutch"]["faces"]
        self.nominal_n = p["clutch"]["nominal_clamp_force_n"]


class AccelFeedbackEcu:
    IDLE, ACTIVE, HANDBACK = 0, 1, 2

    def __init__(self, cal, gain, enabled):
        self.cal = cal
        self.gain = gain  # [Nm per rad/s^2 per s]
        self.enabled = enabled
        self.detect_rate = 200.0  # [Nm/s]
        self.min_active_s, self.max_active_s = 0.4, 2.5
        self.settle_hold_s = 0.3
        self.handback_rate = 2000.0  # [N/s]
        self.min_clamp_n = 500.0
        self.prev = None  # (t_s, wheel-equivalent speed [rad/s], demand [Nm])
        self.wheel_accel = 0.0
        self.mode = self.IDLE
        self.t0 = 0.0
        self.settled_since = None
        self.torque_limit = 0.0
        self.clamp_n = cal.nominal_n
        self.accel_before = 0.0
        self.demand_before = 0.0
        self.load_nm = 0.0
        self.desired = 0.0

    def clamp_for(self, torque_nm):
        return min(max(torque_nm / self.cal.torque_per_n, self.min_clamp_n), self.cal.nominal_n)

    def clutch_torque_for(self, wheel_accel):
        return (self.cal.wheel_inertia * wheel_accel + self.load_nm) / self.cal.ratio

    def step(self, s):
        """One step on a Sensors sample; returns (clamp force [N], ControllerState fields)."""
        c = self.cal
        t = s.header.sim_time_ns * 1e-9
        speed = s.vehicle_speed_mps / c.wheel_radius_m
        demand = s.engine_torque_demand_nm
        demand_rate = 0.0
        prev_demand = demand
        if self.prev is not None and t > self.prev[0]:
            dt = t - self.prev[0]
            self.wheel_accel = (speed - self.prev[1]) / dt
            demand_rate = (demand - self.prev[2]) / dt
            prev_demand = self.prev[2]
        self.prev = (t, speed, demand)

        if self.enabled and self.mode != self.ACTIVE and abs(demand_rate) > self.detect_rate:
            self.mode = self.ACTIVE
            self.t0 = t
            self.settled_since = None
            self.accel_before = self.wheel_accel
            self.demand_before = prev_demand
            # Road load at the wheels from the steady state before the change.
            self.load_nm = c.ratio * prev_demand - c.locked_inertia * self.accel_before
            # Start from the torque the clutch transmits now.
            self.torque_limit = prev_demand - c.engine_inertia * c.ratio * self.wheel_accel

        # Desired: the locked driveline's response to the demand [rad/s^2].
        if self.mode == self.IDLE:
            self.desired = self.wheel_accel
        else:
            self.desired = self.accel_before + c.ratio * (demand - self.demand_before) / c.locked_inertia
        error = self.desired - self.wheel_accel
        active_for = t - self.t0

        if self.mode == self.ACTIVE:
            band = max(0.05 * abs(self.desired * c.wheel_radius_m), 0.05)
            if abs(error * c.wheel_radius_m) < band:
                if self.settled_since is None:
                    self.settled_since = t
            else:
                self.settled_since = None
            settled = self.settled_since is not None and t - self.settled_since >= self.settle_hold_s
            if active_for >= self.max_active_s or (active_for >= self.min_active_s and settled):
                self.mode = self.HANDBACK

        if self.mode == self.IDLE:
            self.clamp_n = c.nominal_n
        elif self.mode == self.ACTIVE:
            cap = min(max(self.clutch_torque_for(self.desired), 0.0), c.nominal_n * c.torque_per_n)
            self.torque_limit = min(max(self.torque_limit + self.gain * error * 0.01, 0.0), cap)
            self.clamp_n = self.clamp_for(self.torque_limit)
        else:
            slip = s.engine_speed_rad_s - c.ratio * s.wheel_speed_rad_s
            ramped = min(self.clamp_n + self.handback_rate * 0.01, c.nominal_n)
            if abs(slip) > 3.0:
                ramped = min(ramped, self.clamp_for(self.clutch_torque_for(self.desired) + 8.0))
            self.clamp_n = ramped
            if self.clamp_n >= c.nominal_n:
                self.mode = self.IDLE
        return self.clamp_n


def percentiles(values_us):
    p = bus.Percentiles()
    if values_us:
        v = sorted(values_us)
        q = lambda f: v[round((len(v) - 1) * f)]
        p.min, p.p50, p.p99, p.p999, p.max = q(0.0), q(0.5), q(0.99), q(0.999), q(1.0)
    return p


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--connect", required=True, help="the run's connect.json (printed by rig run --external controller)")
    ap.add_argument("--gain", type=float, default=600.0, help="I gain K [Nm per rad/s^2 per s]")
    ap.add_argument("--controller", choices=["accel-feedback", "none"], default="accel-feedback")
    ap.add_argument("--session", type=int, help="use this session id instead of the rig's (tests the rig's session check)")
    ap.add_argument("--abi-version", type=int, default=bus.ABI_VERSION, help="claim this ABI version in headers (tests the rig's ABI check)")
    args = ap.parse_args()
    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)

    try:
        with open(args.connect) as f:
            info = json.load(f)
        with open(info["spec"]) as f:
            spec = json.load(f)
        cal = Calibration(spec)
    except (OSError, ValueError, KeyError, IndexError) as e:
        fail(2, f"{args.connect}: {e}")
    if info["abi_version"] != bus.ABI_VERSION:
        fail(2, f"refused: the rig speaks bus ABI {info['abi_version']}, this ECU speaks {bus.ABI_VERSION}")
    services = {s["name"]: s for s in info["services"]}
    for name, t in [("plant/sensors", bus.Sensors), ("controller/command", bus.ClutchCommand),
                    ("controller/state", bus.ControllerState), ("timing/report", bus.TimingReport),
                    ("rig/control", bus.RigControl)]:
        s = services[name]
        if (s["type_name"], s["size"], s["alignment"]) != (t.type_name(), ctypes.sizeof(t), ctypes.alignment(t)):
            fail(2, f"refused: {name} is {s['type_name']} ({s['size']} bytes) at the rig, {t.type_name()} ({ctypes.sizeof(t)} bytes) here")

    iox.set_log_level_from_env_or(iox.LogLevel.Error)
    config = iox.config.default()
    config.global_cfg.root_path = iox.Path.new(info["iceoryx2_root_path"])
    config.global_cfg.prefix = iox.FileName.new(info["iceoryx2_prefix"])
    node = (iox.NodeBuilder.new().name(iox.NodeName.new(f"python-ecu-{os.getpid()}")).config(config)
            .signal_handling_mode(iox.SignalHandlingMode.Disabled).create(iox.ServiceType.Ipc))

    def topic(name, t):
        s = services[name]
        return (node.service_builder(iox.ServiceName.new(name)).publish_subscribe(t)
                .history_size(s["history_size"]).subscriber_max_buffer_size(s["subscriber_max_buffer_size"])
                .max_publishers(s["max_publishers"]).max_subscribers(s["max_subscribers"]).max_nodes(s["max_nodes"])
                .enable_safe_overflow(True).open_or_create())

    def publisher(name, t):
        return topic(name, t).publisher_builder().backpressure_strategy(iox.BackpressureStrategy.DiscardData).create()

    try:
        sensors_sub = topic("plant/sensors", bus.Sensors).subscriber_builder().create()
        control_sub = topic("rig/control", bus.RigControl).subscriber_builder().create()
        command_pub = publisher("controller/command", bus.ClutchCommand)
        state_pub = publisher("controller/state", bus.ControllerState)
        report_pub = publisher("timing/report", bus.TimingReport)
    except Exception as e:  # iceoryx2 raises its own error types (e.g. IncompatibleTypes)
        fail(1, f"opening the rig's services (prefix {info['iceoryx2_prefix']}): {e!r}")

    # Session handshake: the rig's announcement on rig/control (history 1).
    session, start_ns, t_wait = args.session, 0, time.monotonic()
    rig_session = None
    while start_ns == 0:
        while True:
            sample = control_sub.receive()
            if sample is None:
                break
            c = sample.payload().contents
            if c.abi_version != bus.ABI_VERSION:
                fail(2, f"refused rig/control: the rig speaks bus ABI {c.abi_version}, this ECU speaks {bus.ABI_VERSION}")
            rig_session = c.session_id
            if c.stop == 1 or stop_requested:
                fail(1, "stopped before the start")
            start_ns = c.start_mono_ns
        if time.monotonic() - t_wait > info["connect_timeout_s"] + 30.0:
            fail(1, "no start from the rig")
        time.sleep(0.001)
    if session is None:
        session = rig_session

    ecu = AccelFeedbackEcu(cal, args.gain, args.controller != "none")
    period_ns = info["controller_period_ns"]
    lockstep = info["mode"] == "lockstep"
    latest = None
    cycles = misses = max_run = run = rejected = 0
    exec_us, late_us = [], []
    last_header = bus.Header(abi_version=args.abi_version, session_id=session)
    # header.seq is this sender's own count of messages per topic (docs/bus.md):
    # the logger counts losses from it and `rig replay` names messages by it.
    sent = {"command": 0, "state": 0, "report": 0}

    def numbered(h, topic):
        h = bus.Header.from_buffer_copy(h)
        h.seq = sent[topic]
        sent[topic] += 1
        return h

    def publish_step(s):
        nonlocal last_header
        clamp = ecu.step(s)
        # The header of the sensor sample answered (tick, sim time, plant stamp),
        # with this ECU's ABI version, session, count and send time.
        h = bus.Header.from_buffer_copy(s.header)
        h.abi_version = args.abi_version
        h.session_id = session
        h.sent_ns = now_ns()
        used = bus.Consumed(tick=s.header.tick, seq=s.header.seq, valid=1)
        command_pub.send_copy(bus.ClutchCommand(header=numbered(h, "command"), clamp_force_cmd_n=clamp,
                                                sensors_used=used))
        state_pub.send_copy(bus.ControllerState(
            header=numbered(h, "state"), desired_accel_mps2=ecu.desired * cal.wheel_radius_m,
            measured_accel_mps2=ecu.wheel_accel * cal.wheel_radius_m, gain=ecu.gain if ecu.mode == ecu.ACTIVE else 0.0,
            clutch_torque_limit_nm=max(ecu.torque_limit, 0.0), clamp_force_cmd_n=clamp, mode=ecu.mode,
            sensor_tick=s.header.tick))
        last_header = h

    def hold():
        # Before the first sensor sample: the nominal force, tick 0, no sensors_used.
        h = bus.Header(abi_version=args.abi_version, session_id=session, sent_ns=now_ns())
        command_pub.send_copy(bus.ClutchCommand(header=numbered(h, "command"), clamp_force_cmd_n=cal.nominal_n))

    def valid(s):
        return (s.header.abi_version == bus.ABI_VERSION and s.header.session_id == rig_session
                and all(math.isfinite(v) for v in (s.vehicle_speed_mps, s.engine_speed_rad_s, s.wheel_speed_rad_s,
                                                   s.engine_torque_demand_nm)))

    def stopped():
        while True:
            sample = control_sub.receive()
            if sample is None:
                return stop_requested
            c = sample.payload().contents
            if c.session_id == rig_session and c.stop == 1:
                return True

    if lockstep:
        ev = lambda name: node.service_builder(iox.ServiceName.new(name)).event().open_or_create()
        tick_listener = ev("lockstep/plant_tick").listener_builder().create()
        done = ev("lockstep/controller_done").notifier_builder().create()
        finished = False
        while not finished and not stopped():
            for a in tick_listener.timed_wait(iox.Duration.from_millis(50)):
                finished |= a.id.as_value == bus.EVENT_ID_STOP
            while True:
                sample = sensors_sub.receive()
                if sample is None:
                    break
                s = bus.Sensors.from_buffer_copy(sample.payload().contents)
                del sample
                if not valid(s):
                    rejected += 1
                    continue
                if s.header.tick % (period_ns // info["plant_period_ns"]) != 0:
                    continue
                t0 = now_ns()
                publish_step(s)
                done.notify_with_custom_event_id(iox.EventId.new(s.header.tick % bus.TICK_EVENT_ID_MODULUS))
                exec_us.append((now_ns() - t0) * 1e-3)
                cycles += 1
    else:
        k = 0
        while True:
            deadline = start_ns + k * period_ns
            delay = deadline - now_ns()
            if delay > 0:
                time.sleep(delay * 1e-9)
            wake = now_ns()
            late_us.append(max(wake - deadline, 0) * 1e-3)
            if stopped():
                break
            while True:
                sample = sensors_sub.receive()
                if sample is None:
                    break
                s = bus.Sensors.from_buffer_copy(sample.payload().contents)
                del sample
                if valid(s):
                    latest = s
                else:
                    rejected += 1
            if latest is not None:
                publish_step(latest)
            else:
                hold()  # no sensor data yet: hold N_0 (keeps the watchdog fed)
            end = now_ns()
            exec_us.append((end - wake) * 1e-3)
            cycles += 1
            # A cycle ending after the next deadline is a miss; skip overdue ones.
            k += 1
            overdue = (end - (start_ns + k * period_ns)) // period_ns + 1 if end > start_ns + k * period_ns else 0
            if overdue > 0:
                misses += overdue
                run += overdue
                max_run = max(max_run, run)
                k += overdue
            else:
                run = 0

    report = bus.TimingReport(header=numbered(last_header, "report"), process=bus.PROCESS_CONTROLLER, is_final=1, cycles=cycles,
                              deadline_misses=misses, max_consecutive_misses=max_run, rejected_messages=rejected,
                              wake_late_us=percentiles(late_us), exec_us=percentiles(exec_us))
    report.header.sent_ns = now_ns()
    report_pub.send_copy(report)
    print(f"{NAME}: {cycles} cycles, {misses} deadline misses, {rejected} rejected sensor samples", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
