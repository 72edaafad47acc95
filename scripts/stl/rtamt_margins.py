#!/usr/bin/env python3
"""An independent check of the rig's robustness margins: a scenario's
`[[expect.signal]]` assessments translated to signal temporal logic and
evaluated by the STL monitor rtamt (PyPI `rtamt`, pinned by `scripts/rtamt-python.sh`) on a
run's exported signals.

    scripts/rtamt-python.sh scripts/stl/rtamt_margins.py RUN_DIR SCENARIO.toml

RUN_DIR holds the run's CSV export, `plant_1khz.csv` and
`controller_100hz.csv` (`rig run SCENARIO --mode inprocess --csv --out
RUN_DIR`, or `rigs::export::write_csv` of a run folder's `trace.rrd`, as
`tests/tests/rtamt_margins.rs` does), and `run.json` (the run's length,
`drive.duration_s`; else the scenario's, else `--duration`). Prints JSON:
per assessment name, rtamt's robustness at the window start, in the
signal's unit (seconds for a trigger-response), > 0 satisfied, as the
rig's margin.

Semantics: rtamt's discrete-time offline monitor
(`StlDiscreteTimeOfflineSpecification`) on the recorded samples as they are,
one STL time step per sample of the assessed signal (the rig holds samples
zero-order; rtamt's dense-time monitor interpolates linearly between them,
which is not the rig's signal). Each formula is evaluated on the recording
from the window's first sample on (the sample in force at the window's
start, as the rig's window) and its robustness read at that sample, rtamt's
time 0. Translations:

  always C     from F to T  ->  always[0:L] C
  never C      from F to T  ->  always[0:L] (not C)
  eventually C from F to T  ->  eventually[0:L] C
      L = the window's samples (the one in force at F .. the last at or
      before T) as a duration; unbounded `always` / `eventually` when the
      window runs to the end of the recording (the same samples).
  Q < c, <=, >, >=, ==, !=  ->  Q < c, ..., Q == c, Q !== c (rtamt's
      robustness of a comparison is the rig's margin: c - Q, Q - c,
      -|Q - c|, |Q - c|)
  Q in lo..hi               ->  (Q >= lo) and (Q <= hi)
  Q: s | |s| | s - REF | |s - REF|  ->  s, abs(s), s - r, abs(s - r); REF a
      value (a literal in the signal's unit, converted as the rig converts
      rpm, km/h, kN, ms, ...), another signal (held at s's samples), or
      `final` (s's mean over the run's last 0.5 s, as a literal: STL has no
      mean)
  when W then R within D for H from F to T  ->  parametric STL in Boolean
      semantics; the rig's margin there is a time robustness (seconds,
      D minus the worst delay), not STL's space robustness, so:
        phi(d) = always[0:L] (rise(W) -> eventually[0:d] always[0:H] R)
      on the truth signals of W and R (+1 / -1, from rtamt's robustness of
      each condition: true when >= 0 for <=, >=, ==, in, > 0 for <, >,
      !=); rise(W) at the window's first sample is W itself (the rig counts
      W true at the window's start as a trigger). d* = the smallest d for
      which rtamt finds phi(d) true (phi(D), the requirement itself, first;
      then bisection, or doubling above D first); margin = D - d*, seconds.
      Skipped, with the reason, when a trigger is never answered in the
      recording (the rig's margin is then a bound, "late by at least"), on
      a non-uniform grid, or when the window starts between samples. Not
      modelled: a response starting less than H before the recording's end
      (rtamt's always[0:H] there is over the samples left; the rig leaves
      the trigger undecided).

Exit status: 0 (JSON printed, skipped assessments say why), 2 bad input,
3 rtamt missing.
"""

import argparse
import bisect
import csv
import json
import math
import os
import sys

RTAMT_VERSION = "0.4.10"

try:
    import rtamt
except ImportError as e:  # pragma: no cover - CI installs it
    sys.stderr.write(
        "rtamt_margins.py: cannot import rtamt ({}): run it with "
        "scripts/rtamt-python.sh (rtamt {} in its own venv)\n".format(e, RTAMT_VERSION)
    )
    sys.exit(3)

try:
    import tomllib
except ImportError:  # Python < 3.11
    try:
        import tomli as tomllib
    except ImportError:
        sys.stderr.write("rtamt_margins.py: needs Python >= 3.11 (tomllib) or the tomli package\n")
        sys.exit(3)


class BadInput(Exception):
    """The scenario or the run folder cannot be read (exit 2)."""


class Unavailable(Exception):
    """The recording does not decide it (the rig: no margin), or the form
    has no STL counterpart here: the assessment is reported as skipped."""


# ---------------------------------------------------------------------------
# The signal schema (a copy of bus/core/src/signals.rs, checked against the
# CSV header: a schema change fails here instead of misreading a column).

PLANT_CSV = "plant_1khz.csv"
CONTROLLER_CSV = "controller_100hz.csv"

# (file, column prefix, entity, [(name, unit)]) in column order.
SCHEMA = [
    (PLANT_CSV, "", "/engine", [("engine_torque", "Nm"), ("engine_speed", "rad/s")]),
    (PLANT_CSV, "", "/clutch", [
        ("clutch_disc_speed", "rad/s"), ("clutch_slip_speed", "rad/s"),
        ("clutch_friction_torque", "Nm"), ("clutch_capacity", "Nm"),
        ("clamp_force", "N"), ("clutch_stuck", "0/1"), ("clutch_work", "J"),
        ("clutch_slip_angle", "rad")]),
    (PLANT_CSV, "", "/driveline", [
        ("damper_twist", "rad"), ("damper_torque", "Nm"), ("transmission_speed", "rad/s"),
        ("shaft_twist", "rad"), ("shaft_torque", "Nm"), ("backlash_contact", "0/1")]),
    (PLANT_CSV, "", "/vehicle", [
        ("wheel_speed", "rad/s"), ("tire_slip", "-"), ("tire_force", "N"),
        ("vehicle_speed", "m/s"), ("vehicle_accel", "m/s²"), ("vehicle_position", "m")]),
    (PLANT_CSV, "", "/plant", [("overrun", "0/1")]),
    (PLANT_CSV, "sensor_", "/sensors", [
        ("engine_speed", "rad/s"), ("wheel_speed", "rad/s"), ("vehicle_speed", "m/s"),
        ("engine_torque_demand", "Nm"), ("engine_torque", "Nm"), ("road_gradient", "rad"),
        ("gear", "-")]),
    (PLANT_CSV, "actuator_", "/actuator", [
        ("clamp_force", "N"), ("clamp_force_cmd", "N"), ("command_age", "s"),
        ("failsafe", "0/1"), ("overrun", "0/1")]),
    (CONTROLLER_CSV, "", "/controller", [
        ("desired_accel", "m/s²"), ("measured_accel", "m/s²"), ("gain", "Nm/(rad/s²)"),
        ("clutch_torque_limit", "Nm"), ("clamp_force_cmd", "N"), ("engine_torque_limit", "Nm"),
        ("mode", "0 idle|1 active|2 hand-back|3 hand-back timed out"),
        ("sensor_tick", "-"), ("repeated_samples", "-"), ("late_samples", "-"),
        ("overrun", "0/1")]),
    (CONTROLLER_CSV, "cmd_", "/command", [
        ("clamp_force_cmd", "N"), ("engine_torque_limit", "Nm"), ("engine_limit_active", "0/1")]),
]

ALL_SIGNALS = [(entity, name, unit) for (_, _, entity, sigs) in SCHEMA for (name, unit) in sigs]


def lookup(text):
    """A signal by name: bare when in one group only, else entity/name."""
    t = text.strip()
    s = t.lstrip("/")
    if "/" in s:
        e, n = s.rsplit("/", 1)
        entity, name = "/" + e, n
    else:
        entity, name = None, t
    found = [x for x in ALL_SIGNALS if x[1] == name and (entity is None or x[0] == entity)]
    if len(found) == 1:
        return found[0]
    if not found:
        raise BadInput('unknown signal "{}"'.format(t))
    raise BadInput('signal "{}" is in {} groups: write {}'.format(
        t, len(found), " or ".join('"{}/{}"'.format(e, n) for e, n, _ in found)))


# ---------------------------------------------------------------------------
# Units, as rigs/run/src/assess/units.rs: a value in `written` times the factor is
# in the schema's unit.

CONVERSIONS = [
    ("m/s^2", "m/s²", 1.0), ("m/s2", "m/s²", 1.0), ("rpm", "rad/s", math.pi / 30.0),
    ("km/h", "m/s", 1.0 / 3.6), ("kN", "N", 1e3), ("N·m", "Nm", 1.0), ("N*m", "Nm", 1.0),
    ("kJ", "J", 1e3), ("deg", "rad", math.pi / 180.0), ("ms", "s", 1e-3),
    ("us", "µs", 1.0), ("ms", "µs", 1e3), ("s", "µs", 1e6),
]


def has_dimension(unit):
    return not (unit == "-" or unit == "0/1" or "|" in unit)


def factor(written, unit):
    if written == unit:
        return 1.0
    for w, u, f in CONVERSIONS:
        if w == written and u == unit:
            return f
    return None


def split_number(text):
    t = text.strip()
    end = 0
    while end < len(t):
        c = t[end]
        exp_sign = c in "+-" and end > 0 and t[end - 1] in "eE"
        if (c.isdigit() and c.isascii()) or c == "." or (c in "+-" and end == 0) or exp_sign or (
            c in "eE" and end > 0 and any(ch.isdigit() for ch in t[:end])
            and end + 1 < len(t) and (t[end + 1].isdigit() or t[end + 1] in "+-")
        ):
            end += 1
        else:
            break
    return t[:end].strip(), t[end:].strip()


def value_in(text, unit):
    num, written = split_number(text)
    try:
        v = float(num)
    except ValueError:
        raise BadInput('"{}": not a number with a unit'.format(text))
    if not math.isfinite(v):
        raise BadInput('"{}": must be finite'.format(text))
    if not written:
        if has_dimension(unit):
            raise BadInput('"{}" has no unit; the signal is in {}'.format(text, unit))
        return v
    f = factor(written, unit)
    if f is None:
        raise BadInput('"{}": unit {} does not fit {}'.format(text, written, unit))
    return v * f


def seconds(text):
    num, written = split_number(text)
    if not written:
        raise BadInput('"{}" has no unit'.format(text))
    return value_in(text, "s")


# ---------------------------------------------------------------------------
# Conditions and times, as rigs/run/src/assess/expr.rs.

STRICT = {"<", ">", "!="}


def split_op(t):
    if " in " in t:
        l, r = t.split(" in ", 1)
        return l.strip(), "in", r.strip()
    for op in ["<=", ">=", "==", "!=", "<", ">"]:
        i = t.find(op)
        if i >= 0:
            return t[:i].strip(), op, t[i + len(op):].strip()
    return None


def parse_condition(text):
    t = text.strip()
    parts = split_op(t)
    if parts is None:
        raise BadInput('"{}": expected SIGNAL OP VALUE UNIT or SIGNAL in LO..HI UNIT'.format(t))
    lhs, op, rhs = parts
    if lhs.startswith("|") and lhs.endswith("|") and len(lhs) >= 2:
        inner, absolute = lhs[1:-1].strip(), True
    elif "|" in lhs:
        raise BadInput('"{}": absolute value bars must enclose the whole left side'.format(lhs))
    else:
        inner, absolute = lhs, False
    if "-" in inner:
        sig, ref = inner.split("-", 1)
        sig, ref = sig.strip(), ref.strip()
    else:
        sig, ref = inner, None
    signal = lookup(sig)
    unit = signal[2]
    if ref is None:
        minus = None
    elif ref == "final":
        minus = ("final",)
    elif ref[:1].isdigit() or ref[:1] in ".-+":
        minus = ("value", value_in(ref, unit))
    else:
        other = lookup(ref)
        if other[2] != unit:
            raise BadInput('"{}": {} and {} have different units'.format(lhs, sig, ref))
        minus = ("signal", other)
    if op == "in":
        if ".." not in rhs:
            raise BadInput('"{}": expected LO..HI after in'.format(t))
        lo, hi = rhs.split("..", 1)
        hi_unit = split_number(hi)[1]
        if not split_number(lo)[1] and hi_unit:
            lo = "{} {}".format(lo.strip(), hi_unit)
        lo, hi = value_in(lo, unit), value_in(hi, unit)
        if lo > hi:
            raise BadInput('"{}": empty range'.format(t))
        bound = (lo, hi)
    else:
        bound = value_in(rhs, unit)
    return {"text": t, "signal": signal, "minus": minus, "abs": absolute, "op": op, "bound": bound}


ANCHORS = ["start", "end", "event", "activation", "lockup"]


def parse_time(text):
    t = text.strip()
    for a in ANCHORS:
        if t.startswith(a):
            rest = t[len(a):].strip()
            if not rest:
                return (a, 0.0)
            if rest[0] == "+":
                sign = 1.0
            elif rest[0] == "-":
                sign = -1.0
            else:
                raise BadInput('"{}": expected {} + DURATION or - DURATION'.format(t, a))
            d = seconds(rest[1:])
            if d < 0.0:
                raise BadInput('"{}": write the sign once'.format(t))
            return (a, sign * d)
    if t[:1].isdigit() or t[:1] in ".-+":
        return ("start", seconds(t))
    raise BadInput('"{}": expected a time such as "6.3 s" or "event + 300 ms"'.format(t))


def parse_assessments(doc):
    v = doc.get("expect", {}).get("signal", [])
    tables = [v] if isinstance(v, dict) else list(v)
    out = []
    for i, t in enumerate(tables):
        kinds = [k for k in ["always", "never", "eventually", "when"] if k in t]
        if len(kinds) != 1:
            raise BadInput("expect.signal[{}]: give one of always, never, eventually, when".format(i))
        kind = kinds[0]
        a = {
            "index": i,
            "name": t.get("name", ""),
            "kind": kind,
            "from": parse_time(t.get("from", "start")),
            "to": parse_time(t.get("to", "end")),
        }
        if kind == "when":
            a["when"] = parse_condition(t["when"])
            a["then"] = parse_condition(t["then"])
            a["within_s"] = seconds(t["within"])
            a["hold_s"] = seconds(t["for"]) if "for" in t else 0.0
        else:
            a["cond"] = parse_condition(t[kind])
        out.append(a)
    return out


# ---------------------------------------------------------------------------
# The recording: one series per signal, on its own samples.


class Series:
    def __init__(self, ns, v):
        self.ns = ns
        # The rig's time of a sample: its sim_time_ns as f64 * 1e-9.
        self.t = [n * 1e-9 for n in ns]
        self.v = v

    def at(self, t):
        """Index of the sample in force at t (the newest at or before), or -1."""
        return bisect.bisect_right(self.t, t + 1e-12) - 1

    def interval(self):
        if len(self.t) < 2:
            return 0.0
        d = sorted(b - a for a, b in zip(self.t, self.t[1:]))
        return d[len(d) // 2]

    def reach(self):
        return self.t[-1] + self.interval() if self.t else -math.inf

    def window(self, frm, to):
        """Indices (start, end exclusive) of the samples in force during [frm, to]."""
        if frm >= self.reach():
            return (0, 0)
        start = self.at(frm)
        if start < 0:
            start = bisect.bisect_left(self.t, frm)
        end = bisect.bisect_right(self.t, to + 1e-12)
        return (start, max(end, start))


def read_csv(path, file_name):
    groups = [(prefix, entity, sigs) for (f, prefix, entity, sigs) in SCHEMA if f == file_name]
    expected = ["time [s]", "tick [-]"]
    keys = []
    for prefix, entity, sigs in groups:
        for name, unit in sigs:
            expected.append("{}{} [{}]".format(prefix, name, unit))
            keys.append((entity, name))
    with open(path, newline="", encoding="utf-8") as f:
        rows = csv.reader(f)
        header = next(rows)
        if header != expected:
            raise BadInput(
                "{}: the columns are not this script's copy of the signal schema "
                "(bus/core/src/signals.rs): got {}, expected {}".format(path, header, expected))
        cols = {k: ([], []) for k in keys}
        for row in rows:
            # "time [s]" is sim_time_ns / 1e9 in the shortest round-trip form:
            # the nanoseconds come back exactly.
            ns = round(float(row[0]) * 1e9)
            for k, cell in zip(keys, row[2:]):
                if cell != "":
                    cols[k][0].append(ns)
                    cols[k][1].append(float(cell))
    return {k: Series(ns, v) for k, (ns, v) in cols.items() if ns}


class Recording:
    def __init__(self, run_dir, duration_s):
        self.signals = {}
        for name in (PLANT_CSV, CONTROLLER_CSV):
            p = os.path.join(run_dir, name)
            if not os.path.isfile(p):
                raise BadInput("{}: missing (write it with `rig run ... --csv`)".format(p))
            self.signals.update(read_csv(p, name))
        self.duration_s = duration_s

    def get(self, sig):
        s = self.signals.get((sig[0], sig[1]))
        if s is None:
            raise Unavailable("no {}/{} in the recording".format(sig[0], sig[1]))
        return s

    def reach(self):
        s = self.signals.get(("/vehicle", "vehicle_accel"))
        if s is not None:
            return s.reach()
        return max((x.reach() for x in self.signals.values()), default=-math.inf)

    def complete(self):
        return self.reach() >= self.duration_s - 1e-9

    def event(self):
        d = self.signals.get(("/sensors", "engine_torque_demand"))
        if d is None:
            raise Unavailable("no /sensors/engine_torque_demand in the recording")
        d0 = d.v[0]
        for i, x in enumerate(d.v):
            if abs(x - d0) > 0.5:
                return d.t[max(i - 1, 0)]
        raise Unavailable("the torque demand never steps in the recording")

    def anchor(self, a):
        if a == "start":
            return 0.0
        if a == "end":
            return self.duration_s
        if a == "event":
            return self.event()
        if a == "activation":
            mode = self.signals.get(("/controller", "mode"))
            if mode is None:
                raise Unavailable("no /controller/mode in the recording")
            for t, m in zip(mode.t, mode.v):
                if m >= 1.0:
                    return t
            raise Unavailable("the ECU never left idle")
        if a == "lockup":
            event = self.event()
            stuck = self.signals.get(("/clutch", "clutch_stuck"))
            if stuck is None:
                raise Unavailable("no /clutch/clutch_stuck in the recording")
            if not self.complete():
                raise Unavailable("the run did not reach its end: lockup unknown")
            if stuck.v[-1] != 1.0:
                raise Unavailable("the clutch was slipping at the end of the run")
            first = bisect.bisect_left(stuck.t, event)
            for i in range(len(stuck.v) - 1, first - 1, -1):
                if stuck.v[i] != 1.0:
                    return stuck.t[min(i + 1, len(stuck.v) - 1)]
            return event
        raise BadInput("unknown anchor " + a)

    def place(self, tr):
        return self.anchor(tr[0]) + tr[1]


# ---------------------------------------------------------------------------
# Translation to rtamt.


def var_name(sig):
    return "{}_{}".format(sig[0].strip("/"), sig[1])


def lit(x):
    # float(repr(x)) == x: rtamt parses a literal with float().
    return repr(float(x))


def final_value(main):
    end = main.t[-1]
    tail = [v for t, v in zip(main.t, main.v) if t > end - 0.5]
    total = 0.0
    for v in tail:  # left to right, as the rig's iter().sum()
        total += v
    return total / max(len(tail), 1)


def held_at(other, ts):
    """`other` held (zero-order) at the times ts; NaN before its first sample."""
    out = []
    for t in ts:
        i = other.at(t)
        out.append(other.v[i] if i >= 0 else math.nan)
    return out


def condition_stl(rec, c, grid, data):
    """The STL predicate of a condition; its inputs are added to `data`, on
    the samples of `grid`."""
    sig = c["signal"]
    main = rec.get(sig)
    name = var_name(sig)
    data[name] = main.v if main is grid else held_at(main, grid.t)
    q = name
    m = c["minus"]
    if m is not None:
        if m[0] == "value":
            q = "{} - {}".format(name, lit(m[1]))
        elif m[0] == "final":
            if not rec.complete():
                raise Unavailable("the final value of {} is unknown: the run did not reach its end".format(name))
            q = "{} - {}".format(name, lit(final_value(main)))
        else:
            other = rec.get(m[1])
            oname = var_name(m[1])
            if oname != name:
                data[oname] = held_at(other, grid.t)
            q = "{} - {}".format(name, oname)
    if c["abs"]:
        q = "abs({})".format(q)
    op, b = c["op"], c["bound"]
    if op == "in":
        stl = "(({q}) >= {lo}) and (({q}) <= {hi})".format(q=q, lo=lit(b[0]), hi=lit(b[1]))
    else:
        stl = "({}) {} {}".format(q, "!==" if op == "!=" else op, lit(b))
    return stl


def period_ns(series):
    if len(series.ns) < 2:
        return None
    d = sorted(b - a for a, b in zip(series.ns, series.ns[1:]))
    return d[len(d) // 2]


def unit_of(p_ns):
    for unit, ns in (("s", 10**9), ("ms", 10**6), ("us", 10**3)):
        if p_ns % ns == 0:
            return unit, p_ns // ns
    return "ns", p_ns


def bound(k, p_ns):
    """k samples as an rtamt time bound, in the sampling period's unit."""
    unit, per = unit_of(p_ns)
    return "{}{}".format(k * per, unit)


def evaluate(stl, data, p_ns):
    spec = rtamt.StlDiscreteTimeOfflineSpecification()
    for k in data:
        if k != "time":
            spec.declare_var(k, "float")
    spec.spec = stl
    unit, per = unit_of(p_ns)
    spec.set_sampling_period(per, unit, 0.1)
    spec.parse()
    return [r for _, r in spec.evaluate(data)]


def window_stl(op, inner, k, to_end, p_ns):
    """`always` / `eventually` over the first k + 1 samples (unbounded when
    they run to the end of the recording: the same samples)."""
    if to_end:
        return "{}({})".format(op, inner)
    return "{}[0:{}]({})".format(op, bound(k, p_ns), inner)


def suffix(data, i0):
    """The recording from sample i0 on: rtamt's time 0 is the window's start."""
    return {k: v[i0:] for k, v in data.items()}


def bounds_form(rec, a, frm, to):
    c = a["cond"]
    grid = rec.get(c["signal"])
    data = {"time": list(grid.ns)}
    pred = condition_stl(rec, c, grid, data)
    i0, end = grid.window(frm, to)
    if end <= i0:
        raise Unavailable("no samples in the window")
    i1 = end - 1
    p_ns = period_ns(grid) or 1
    to_end = i1 == len(grid.ns) - 1
    if a["kind"] == "always":
        stl = window_stl("always", pred, i1 - i0, to_end, p_ns)
    elif a["kind"] == "never":
        stl = window_stl("always", "not({})".format(pred), i1 - i0, to_end, p_ns)
    else:
        stl = window_stl("eventually", pred, i1 - i0, to_end, p_ns)
    rob = evaluate(stl, suffix(data, i0), p_ns)
    return {
        "robustness": rob[0],
        "at_s": grid.t[i0],
        "stl": stl,
        "sampling_period_s": p_ns * 1e-9,
        "samples": [i0, i1],
    }


def truth(rec, c, grid):
    """The condition's truth per sample of `grid` as a Boolean signal (+1
    true, -1 false), from rtamt's robustness of its predicate: true when
    >= 0 for <=, >=, ==, in; > 0 for the strict <, >, !=."""
    data = {"time": list(grid.ns)}
    pred = condition_stl(rec, c, grid, data)
    rob = evaluate(pred, data, period_ns(grid) or 1)
    strict = c["op"] in STRICT
    return [1.0 if (r > 0.0 if strict else r >= 0.0) else -1.0 for r in rob], pred


def response_form(rec, a, frm, to):
    w_sig, r_sig = a["when"]["signal"], a["then"]["signal"]
    ws, rs = rec.get(w_sig), rec.get(r_sig)
    # One STL time step: the finer of the two signals' samples.
    grid = rs if len(rs.ns) >= len(ws.ns) else ws
    other = ws if grid is rs else rs
    gset = set(grid.ns)
    if any(n not in gset for n in other.ns):
        raise Unavailable("skipped: the trigger's and the response's samples are on different grids")
    p_ns = period_ns(grid)
    if p_ns is None or any(b - a_ != p_ns for a_, b in zip(grid.ns, grid.ns[1:])):
        raise Unavailable("skipped: the samples are not uniform (STL's discrete time counts samples, "
                          "the rig's within/for are seconds)")
    i0, end = grid.window(frm, to)
    if end <= i0:
        raise Unavailable("no samples in the window")
    if abs(grid.t[i0] - frm) > 1e-9:
        raise Unavailable("skipped: the window starts between samples (the rig times a trigger "
                          "there from the window's start)")
    w_true, w_pred = truth(rec, a["when"], grid)
    r_true, r_pred = truth(rec, a["then"], grid)
    i1 = end - 1
    n = len(grid.ns)
    to_end = i1 == n - 1
    period_s = p_ns * 1e-9
    hold = int(math.floor(a["hold_s"] / period_s + 1e-9))
    # From the window's first sample on: there rise(W) is W itself (rtamt's
    # rise at time 0), as the rig counts W true at the window's start.
    data = suffix({"time": list(grid.ns), "w": w_true, "r": r_true}, i0)

    def phi(d):
        f = "eventually[0:{}](always[0:{}](r))".format(bound(d, p_ns), bound(hold, p_ns))
        return window_stl("always", "(rise(w)) -> ({})".format(f), i1 - i0, to_end, p_ns)

    cache = {}

    def holds(d):
        if d not in cache:
            cache[d] = evaluate(phi(d), data, p_ns)[0] > 0.0
        return cache[d]

    w = data["w"]
    triggers = sum(1 for i in range(0, i1 - i0 + 1) if w[i] > 0.0 and (i == 0 or w[i - 1] < 0.0))
    if triggers == 0:
        raise Unavailable("never triggered (vacuously true; the rig reports no margin)")
    dmax = n - 1 - i0
    # The smallest deadline d (samples) for which rtamt finds phi(d) true
    # (phi is monotone in d). The first evaluation is the requirement itself,
    # phi(within); from there bisection below it, or doubling above it first.
    d_within = min(int(round(a["within_s"] / period_s)), dmax)
    if holds(d_within):
        lo, hi = -1, d_within
    else:
        lo, hi = d_within, min(max(2 * d_within, 1), dmax)
        while not holds(hi):
            if hi == dmax:
                raise Unavailable(
                    "skipped: a trigger gets no response in the recording; the rig's margin "
                    "is then a bound (late by at least ...), which has no STL robustness")
            lo, hi = hi, min(2 * hi, dmax)
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if holds(mid):
            hi = mid
        else:
            lo = mid
    return {
        "robustness": a["within_s"] - hi * period_s,
        "at_s": grid.t[i0],
        "sampling_period_s": period_s,
        "samples": [i0, i1],
        "triggers": triggers,
        "deadline_samples": hi,
        "stl": phi(hi).replace("rise(w)", "rise(W)").replace("(r)", "(R)"),
        "stl_truth": {"W": w_pred, "R": r_pred},
        "evaluations": len(cache),
    }


def unit_of_assessment(a):
    return "s" if a["kind"] == "when" else a["cond"]["signal"][2]


def run(run_dir, scenario, duration):
    with open(scenario, "rb") as f:
        doc = tomllib.load(f)
    run_json = os.path.join(run_dir, "run.json")
    if duration is None and os.path.isfile(run_json):
        with open(run_json, encoding="utf-8") as f:
            duration = json.load(f).get("drive", {}).get("duration_s")
    if duration is None:
        duration = doc.get("drive", {}).get("duration_s")
    if duration is None:
        raise BadInput("the run's length is unknown: no run.json in {}, no drive.duration_s; pass --duration".format(run_dir))
    assessments = parse_assessments(doc)
    rec = Recording(run_dir, float(duration))
    out = {}
    for a in assessments:
        key = a["name"] or "#{}".format(a["index"])
        while key in out:
            key += "'"
        entry = {"index": a["index"], "name": a["name"], "form": a["kind"], "unit": unit_of_assessment(a)}
        try:
            frm, to = rec.place(a["from"]), rec.place(a["to"])
            entry["window_s"] = [frm, to]
            if frm > to:
                raise Unavailable("empty window")
            if a["kind"] == "when":
                entry.update(response_form(rec, a, frm, to))
            else:
                entry.update(bounds_form(rec, a, frm, to))
        except Unavailable as e:
            entry["robustness"] = None
            entry["skipped"] = str(e)
        r = entry.get("robustness")
        if r is not None and not math.isfinite(r):
            # JSON has no infinities (the rig's report writes them as null).
            entry["robustness"] = None
            entry["non_finite"] = repr(r)
        out[key] = entry
    return {
        "monitor": "rtamt",
        "rtamt_version": _rtamt_version(),
        "semantics": "STL, discrete time, offline (rtamt.StlDiscreteTimeOfflineSpecification): one step per recorded sample",
        "run_dir": run_dir,
        "scenario": scenario,
        "duration_s": float(duration),
        "assessments": out,
    }


def _rtamt_version():
    try:
        from importlib.metadata import version
        return version("rtamt")
    except Exception:
        return None


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run_dir", help="run folder with plant_1khz.csv, controller_100hz.csv (and run.json)")
    ap.add_argument("scenario", help="the scenario TOML with [[expect.signal]] assessments")
    ap.add_argument("--duration", type=float, default=None, help="the run's nominal length [s] (default: run.json's)")
    args = ap.parse_args()
    try:
        result = run(args.run_dir, args.scenario, args.duration)
    except (BadInput, OSError, KeyError, tomllib.TOMLDecodeError) as e:
        sys.stderr.write("rtamt_margins.py: {}\n".format(e))
        return 2
    json.dump(result, sys.stdout, indent=2, ensure_ascii=False, allow_nan=True)
    sys.stdout.write("\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
