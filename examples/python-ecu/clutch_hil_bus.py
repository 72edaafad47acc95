"""The clutch-hil bus ABI in Python (ctypes), for the iceoryx2 PyPI package.

Mirrors bus/include/clutch_hil_bus.h (and bus/src/msg.rs): same field order,
types and explicit padding, so ctypes lays the structs out exactly like the
C compiler and Rust do. bus/tests/abi.rs checks every struct of this file
field by field (name, offset, size, alignment, type name) against the Rust
types the C header is checked against, and the constants; the end-to-end
test tests/tests/python_ecu.rs runs it against a real rig.

Each struct's `type_name()` is the stable iceoryx2 type name the rig uses:
the iceoryx2 Python package takes the payload's type name from this
classmethod (ctypes structs have no name of their own), and iceoryx2 refuses
to connect a port whose payload name, size or alignment differ from the
service's.
"""

import ctypes

ABI_VERSION = 2

TICK_EVENT_ID_MODULUS = 250
EVENT_ID_STOP = 251

PROCESS_PLANT = 0
PROCESS_ACTUATOR = 1
PROCESS_CONTROLLER = 2


class _Payload(ctypes.Structure):
    _type_name = ""

    @classmethod
    def type_name(cls) -> str:
        return cls._type_name


class Header(_Payload):
    _type_name = "clutch_hil::Header"
    _fields_ = [
        ("abi_version", ctypes.c_uint32),
        ("seq", ctypes.c_uint32),
        ("session_id", ctypes.c_uint64),
        ("tick", ctypes.c_uint64),
        ("sim_time_ns", ctypes.c_uint64),
        ("plant_stamp_ns", ctypes.c_uint64),
        ("sent_ns", ctypes.c_uint64),
    ]


class Consumed(_Payload):
    """The producer sample a step used (consumption map); valid 0: none."""
    _type_name = "clutch_hil::Consumed"
    _fields_ = [
        ("tick", ctypes.c_uint64),
        ("seq", ctypes.c_uint32),
        ("valid", ctypes.c_uint32),
    ]


class Sensors(_Payload):
    _type_name = "clutch_hil::Sensors"
    _fields_ = [
        ("header", Header),
        ("engine_speed_rad_s", ctypes.c_double),
        ("wheel_speed_rad_s", ctypes.c_double),
        ("vehicle_speed_mps", ctypes.c_double),
        ("engine_torque_demand_nm", ctypes.c_double),
        ("engine_torque_nm", ctypes.c_double),
        ("road_gradient_rad", ctypes.c_double),
        ("gear", ctypes.c_uint32),
        ("_pad", ctypes.c_uint32),
    ]


class PlantState(_Payload):
    """plant/state, 1 kHz: full plant truth (for logging)."""
    _type_name = "clutch_hil::PlantState"
    _fields_ = [("header", Header)] + [(n, ctypes.c_double) for n in (
        "engine_torque_nm", "engine_speed_rad_s", "clutch_disc_speed_rad_s", "clutch_slip_speed_rad_s",
        "clutch_friction_torque_nm", "clutch_capacity_nm", "clamp_force_n", "damper_twist_rad",
        "damper_torque_nm", "transmission_speed_rad_s", "shaft_twist_rad", "shaft_torque_nm",
        "wheel_speed_rad_s", "tire_slip", "tire_force_n", "vehicle_speed_mps", "vehicle_accel_mps2",
        "vehicle_position_m", "clutch_work_j", "clutch_slip_angle_rad")] + [
        ("clutch_stuck", ctypes.c_uint32),
        ("backlash_contact", ctypes.c_uint32),
        ("overrun", ctypes.c_uint32),
        ("_pad", ctypes.c_uint32),
        ("actuator_used", Consumed),
        ("command_used", Consumed),
    ]


class ClutchCommand(_Payload):
    _type_name = "clutch_hil::ClutchCommand"
    _fields_ = [
        ("header", Header),
        ("clamp_force_cmd_n", ctypes.c_double),
        ("engine_torque_limit_nm", ctypes.c_double),
        ("engine_limit_active", ctypes.c_uint32),
        ("_pad", ctypes.c_uint32),
        ("sensors_used", Consumed),
    ]


class ControllerState(_Payload):
    _type_name = "clutch_hil::ControllerState"
    _fields_ = [
        ("header", Header),
        ("desired_accel_mps2", ctypes.c_double),
        ("measured_accel_mps2", ctypes.c_double),
        ("gain", ctypes.c_double),
        ("clutch_torque_limit_nm", ctypes.c_double),
        ("clamp_force_cmd_n", ctypes.c_double),
        ("engine_torque_limit_nm", ctypes.c_double),
        ("mode", ctypes.c_uint32),
        ("overrun", ctypes.c_uint32),
        ("sensor_tick", ctypes.c_uint64),
        ("repeated_samples", ctypes.c_uint32),
        ("late_samples", ctypes.c_uint32),
    ]


class ActuatorState(_Payload):
    """actuator/state, 1 kHz: the plant applies clamp_force_n."""
    _type_name = "clutch_hil::ActuatorState"
    _fields_ = [
        ("header", Header),
        ("clamp_force_n", ctypes.c_double),
        ("clamp_force_cmd_n", ctypes.c_double),
        ("command_age_s", ctypes.c_double),
        ("command_stamp_ns", ctypes.c_uint64),
        ("failsafe", ctypes.c_uint32),
        ("overrun", ctypes.c_uint32),
        ("sensors_used", Consumed),
        ("command_used", Consumed),
    ]


class Percentiles(_Payload):
    _type_name = "clutch_hil::Percentiles"
    _fields_ = [(n, ctypes.c_double) for n in ("min", "p50", "p99", "p999", "max")]


class TimingReport(_Payload):
    _type_name = "clutch_hil::TimingReport"
    _fields_ = [
        ("header", Header),
        ("process", ctypes.c_uint32),
        ("is_final", ctypes.c_uint32),
        ("cycles", ctypes.c_uint64),
        ("deadline_misses", ctypes.c_uint64),
        ("max_consecutive_misses", ctypes.c_uint64),
        ("rejected_messages", ctypes.c_uint64),
        ("send_failures", ctypes.c_uint64),
        ("receive_failures", ctypes.c_uint64),
        ("cycle_allocations", ctypes.c_uint64),
        ("wake_late_us", Percentiles),
        ("exec_us", Percentiles),
        ("period_jitter_us", Percentiles),
        ("e2e_latency_us", Percentiles),
    ]


class RigControl(_Payload):
    _type_name = "clutch_hil::RigControl"
    _fields_ = [
        ("session_id", ctypes.c_uint64),
        ("start_mono_ns", ctypes.c_uint64),
        ("stop", ctypes.c_uint32),
        ("abi_version", ctypes.c_uint32),
    ]


# Sizes the C header / Rust types have (checked at import: a mistake here
# would otherwise only show as iceoryx2 refusing the service).
SIZES = {
    Header: 48,
    Sensors: 104,
    Consumed: 16,
    PlantState: 256,
    ClutchCommand: 88,
    ControllerState: 120,
    ActuatorState: 120,
    Percentiles: 40,
    TimingReport: 272,
    RigControl: 24,
}
for _t, _n in SIZES.items():
    assert ctypes.sizeof(_t) == _n and ctypes.alignment(_t) == 8, (_t.__name__, ctypes.sizeof(_t))
