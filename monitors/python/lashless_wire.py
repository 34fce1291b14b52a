"""ctypes mirrors of the Lashless wire types (`shared/src/wire.rs`) and topic names
(`shared/src/topics.rs`), for Python peers of a running loop.

These classes are protocol, exactly like their Rust originals: field order, types and
sizes follow the `#[repr(C)]` structs field by field, and `type_name()` returns the
Rust `#[type_name(...)]`, so iceoryx2 refuses to connect (`IncompatibleTypes`) when the
two sides disagree instead of handing out garbage. The size and alignment asserts at
the bottom are the Rust `const _: () = assert!(size_of ...)` values; keep both in step
and bump the `.vN` of a type on every layout change.
"""

import ctypes
import math
import re

NAME_LEN = 32
"""Length of a fixed instance-name field in bytes (UTF-8, zero padded)."""
STATE_LEN = 8
"""Floats a controller publishes as its internal state, for bumpless handover."""
HORIZON = 64
"""Ticks of torque an `ActuatorSample` plans ahead for the plant's watchdog."""
DETAIL_LEN = 96
"""Length of the free-text field of an event, bytes."""
REPLY_INSTANCES = 16
"""Instances listed in a `CommandReply`."""

FLAG_END_OF_RUN = 1 << 0
FLAG_FALLBACK = 1 << 1
FLAG_SATURATED = 1 << 2
FLAG_TRUTH = 1 << 3
FLAG_CREEP = 1 << 4
FLAG_MISSED = 1 << 5
FLAG_STALLED = 1 << 6
FLAG_PREDICTED = 1 << 7

COMMAND_SWAP = 1
COMMAND_STATUS = 2

INSTANCE_BACKLASH = 1 << 0
INSTANCE_WARM = 1 << 1
INSTANCE_ACTIVE = 1 << 2

MODES = {0: "contact", 1: "accelerate", 2: "decelerate"}
"""`ModeCode` wire values."""
SLOTS = {0: "contact", 1: "backlash"}
"""`Slot` wire values."""
LAWS = {1: "linear", 2: "paper", 3: "pi-p", 4: "none", 5: "adaptive", 6: "inverse"}
"""`LawKind` wire codes (`ControlSample.law`, `CommandReply.instance_law`)."""
EVENT_KINDS = {
    1: "mode",
    2: "rejected",
    3: "deadline_miss",
    4: "saturated",
    5: "peer_lost",
    6: "swap",
    7: "failover",
    8: "watchdog",
    9: "rejoined",
    10: "gap_estimate",
    11: "traversal",
    12: "sensor_delay",
}
"""`EventKind` wire values and the short names Rust uses in `events.csv`."""

_u8, _i8, _u32, _i32, _u64, _f64 = (
    ctypes.c_uint8,
    ctypes.c_int8,
    ctypes.c_uint32,
    ctypes.c_int32,
    ctypes.c_uint64,
    ctypes.c_double,
)
_Name = _u8 * NAME_LEN
_Detail = _u8 * DETAIL_LEN

PADDING = ("reserved",)
"""Fields that are padding (always zero); `to_dict` leaves them out."""
TEXT_FIELDS = (
    "contact_instance",
    "backlash_instance",
    "instance",
    "detail",
    "target",
    "from_",
    "to",
    "reason",
)
"""Byte fields that hold zero-padded UTF-8 text."""
TEXT_ARRAYS = ("active", "instances")
"""Arrays of such text fields."""


class Exit(Exception):
    """Ends a client program (`echo.py`, `zenoh_echo.py`) with `code` after printing
    `message` to stderr: 0 done, 1 runtime failure, 2 bad input."""

    def __init__(self, code: int, message: str = ""):
        super().__init__(message)
        self.code = code
        self.message = message


def decode_name(field) -> str:
    """Decodes a zero-padded name field; invalid UTF-8 from a peer becomes `"?"`, as in Rust."""
    raw = bytes(field)
    end = raw.find(b"\0")
    raw = raw if end < 0 else raw[:end]
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError:
        return "?"


class _Wire(ctypes.Structure):
    """Common helpers of every wire type."""

    _TYPE_NAME = ""

    @classmethod
    def type_name(cls) -> str:
        """The iceoryx2 type identity, equal to the Rust `#[type_name(...)]`."""
        return cls._TYPE_NAME

    def to_dict(self) -> dict:
        """Every field by name, in wire order, as plain Python values: names decoded to
        `str`, arrays to lists; padding left out."""
        out = {}
        for name, _ in self._fields_:
            if name in PADDING:
                continue
            value = getattr(self, name)
            key = "from" if name == "from_" else name
            if name in TEXT_FIELDS:
                out[key] = decode_name(value)
            elif name in TEXT_ARRAYS:
                out[key] = [decode_name(v) for v in value]
            elif isinstance(value, ctypes.Array):
                out[key] = [list(v) if isinstance(v, ctypes.Array) else v for v in value]
            else:
                out[key] = value
        return out


class SensorSample(_Wire):
    """`sensor`: what the plant (or a hardware driver) measured at t_k = k·Ts.
    Angles rad, speeds rad/s, torques N·m; `truth_*` valid only with `FLAG_TRUTH`."""

    _TYPE_NAME = "lashless.SensorSample.v2"
    _fields_ = [
        ("tick", _u64),
        ("t", _f64),
        ("theta_m", _f64),
        ("theta_l", _f64),
        ("truth_theta_m", _f64),
        ("truth_theta_l", _f64),
        ("truth_omega_m", _f64),
        ("truth_omega_l", _f64),
        ("truth_shaft_torque", _f64),
        ("applied_torque", _f64),
        ("deadline_misses", _u64),
        ("truth_contact", _i32),
        ("flags", _u32),
    ]


class ReferenceSample(_Wire):
    """`reference`: θr at tick k (rad) with θ̇r (rad/s) and θ̈r (rad/s²)."""

    _TYPE_NAME = "lashless.ReferenceSample.v1"
    _fields_ = [
        ("tick", _u64),
        ("t", _f64),
        ("theta", _f64),
        ("d_theta", _f64),
        ("dd_theta", _f64),
        ("flags", _u32),
        ("reserved", _u32),
    ]


class CycleSample(_Wire):
    """`cycle`: everything a controller needs for tick k, from the supervisor (v3: with
    the gap estimate â, its σ and the estimated flanks)."""

    _TYPE_NAME = "lashless.CycleSample.v3"
    _fields_ = [
        ("tick", _u64),
        ("t", _f64),
        ("theta_r", _f64),
        ("delta_theta_r", _f64),
        ("d_theta_r", _f64),
        ("dd_theta_r", _f64),
        ("theta_m", _f64),
        ("theta_l", _f64),
        ("omega_m_hat", _f64),
        ("omega_l_hat", _f64),
        ("error", _f64),
        ("theta_d", _f64),
        ("a_nominal", _f64),
        ("a_estimate", _f64),
        ("a_sigma", _f64),
        ("flank", _f64 * 2),
        ("flank_sigma", _f64 * 2),
        ("entry_theta_m", _f64),
        ("entry_theta_m_prev", _f64),
        ("entry_gap", _f64),
        ("applied_prev", _f64),
        ("handover_u", _f64 * 2),
        ("handover_state", (_f64 * STATE_LEN) * 2),
        ("active", _Name * 2),
        ("mode", _u8),
        ("direction", _i8),
        ("active_law", _u8 * 2),
        ("flags", _u32),
    ]


class ControlSample(_Wire):
    """`control/<slot>`: one controller instance's output u (N·m) for tick k."""

    _TYPE_NAME = "lashless.ControlSample.v1"
    _fields_ = [
        ("tick", _u64),
        ("u", _f64),
        ("contact_gain", _f64),
        ("state", _f64 * STATE_LEN),
        ("instance", _Name),
        ("slot", _u8),
        ("law", _u8),
        ("reserved", _u8 * 2),
        ("flags", _u32),
    ]


class ActuatorSample(_Wire):
    """`actuator`: the motor torque Tm (N·m) the supervisor commands for [t_k, t_{k+1})."""

    _TYPE_NAME = "lashless.ActuatorSample.v2"
    _fields_ = [
        ("tick", _u64),
        ("torque", _f64),
        ("contact_instance", _Name),
        ("backlash_instance", _Name),
        ("mode", _u8),
        ("direction", _i8),
        ("reserved", _u8 * 2),
        ("flags", _u32),
        ("horizon_len", _u32),
        ("reserved2", _u32),
        ("horizon", _f64 * HORIZON),
    ]


class EventSample(_Wire):
    """`events`: something noteworthy happened at a tick (`value` may be NaN)."""

    _TYPE_NAME = "lashless.EventSample.v1"
    _fields_ = [
        ("tick", _u64),
        ("value", _f64),
        ("kind", _u32),
        ("reserved", _u32),
        ("detail", _Detail),
    ]


class CommandRequest(_Wire):
    """`command` (request): an operator request to the supervisor."""

    _TYPE_NAME = "lashless.CommandRequest.v1"
    _fields_ = [
        ("kind", _u32),
        ("slot", _u32),
        ("target", _Name),
    ]


class CommandReply(_Wire):
    """`command` (response): the supervisor's answer (v2: with the gap estimate â, its σ
    and the nominal a, rad). `from` is a Python keyword, so the field is `from_` here
    (and `from` in `to_dict`)."""

    _TYPE_NAME = "lashless.CommandReply.v2"
    _fields_ = [
        ("tick", _u64),
        ("du", _f64),
        ("uptime_s", _f64),
        ("rate_hz", _f64),
        ("deadline_misses", _u64),
        ("failovers", _u64),
        ("swaps", _u64),
        ("a_estimate", _f64),
        ("a_sigma", _f64),
        ("a_nominal", _f64),
        ("accepted", _u32),
        ("slot", _u32),
        ("from_", _Name),
        ("to", _Name),
        ("reason", _Detail),
        ("active", _Name * 2),
        ("instances", _Name * REPLY_INSTANCES),
        ("instance_flags", _u8 * REPLY_INSTANCES),
        ("instance_law", _u8 * REPLY_INSTANCES),
    ]


# The Rust compile-time layout guards, mirrored.
for _t, _size in (
    (SensorSample, 96),
    (ReferenceSample, 48),
    (CycleSample, 400),
    (ControlSample, 128),
    (ActuatorSample, 96 + 8 * HORIZON),
    (EventSample, 120),
    (CommandRequest, 40),
    (CommandReply, 856),
):
    assert ctypes.sizeof(_t) == _size, f"{_t.__name__}: {ctypes.sizeof(_t)} bytes, Rust has {_size}"
    _align = 4 if _t is CommandRequest else 8
    assert ctypes.alignment(_t) == _align, f"{_t.__name__}: alignment {ctypes.alignment(_t)}"

TOPICS = {
    "sensor": SensorSample,
    "reference": ReferenceSample,
    "cycle": CycleSample,
    "control/contact": ControlSample,
    "control/backlash": ControlSample,
    "actuator": ActuatorSample,
    "events": EventSample,
}
"""Every loop topic (`topics::ALL`, in data-flow order) and its payload type."""

COMMAND = "command"
"""The request-response command channel (`CommandRequest` → `CommandReply`)."""

QOS = dict(
    max_publishers=8,
    max_subscribers=16,
    max_nodes=32,
    subscriber_max_buffer_size=2048,
    subscriber_max_borrowed_samples=2,
)
"""The QoS every loop service is created with (`io::ipc`: `MAX_PUBLISHERS`,
`MAX_SUBSCRIBERS`, `MAX_NODES`, `RECORDER_BUFFER`; two borrowed samples), so that
whichever process comes first, the others can open what it created."""
LOOP_BUFFER = 16
"""The queue depth of a loop consumer (`ipc::LOOP_BUFFER`)."""
DATA_READY = 1
"""The event id published after every sample (`ipc::DATA_READY`)."""

MAX_NAMESPACE_LEN = 38
"""The longest namespace (`topics::MAX_NAMESPACE_LEN`: iceoryx2's socket paths must fit)."""
_NAMESPACE = re.compile(r"[A-Za-z0-9_-]{1,%d}" % MAX_NAMESPACE_LEN)


def validate_namespace(ns: str) -> None:
    """Raises `ValueError` naming the value unless `ns` is 1–38 characters of
    `[A-Za-z0-9_-]` (the rule of `topics::validate_namespace`)."""
    if not _NAMESPACE.fullmatch(ns):
        raise ValueError(
            f"namespace {ns!r} is invalid: use 1-38 characters from A-Z, a-z, 0-9, '-' and '_'"
        )


def service_name(namespace: str, topic: str) -> str:
    """The full service name of `topic` in `namespace`: `lashless/<namespace>/<topic>`."""
    return f"lashless/{namespace}/{topic}"


def prefix(namespace: str) -> str:
    """The iceoryx2 file prefix of a namespace (`ipc::prefix`)."""
    return f"lashless_{namespace}_"


def json_safe(value):
    """`value` with non-finite floats replaced by `None`, so the output is strict JSON."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, list):
        return [json_safe(v) for v in value]
    return value


_SCALARS = {_u8: "u8", _i8: "i8", _u32: "u32", _i32: "i32", _u64: "u64", _f64: "f64"}


def _type_text(ctype) -> str:
    """`f64`, `f64[2]`, `f64[2][8]`, `u8[32]` for a ctypes field type."""
    dims = []
    while hasattr(ctype, "_length_"):
        dims.append(ctype._length_)
        ctype = ctype._type_
    return _SCALARS[ctype] + "".join(f"[{n}]" for n in dims)


def layout() -> dict:
    """Every mirrored type's layout by type name: its size and its fields as
    `[name, offset, type]` in declaration order (a test compares it with the Rust field
    tables that `docs/wire-layout.md` is generated from)."""
    types = dict.fromkeys(list(TOPICS.values()) + [CommandRequest, CommandReply])
    return {
        cls.type_name(): {
            "size": ctypes.sizeof(cls),
            "fields": [
                ["from" if name == "from_" else name, getattr(cls, name).offset, _type_text(ctype)]
                for name, ctype in cls._fields_
            ],
        }
        for cls in types
    }


if __name__ == "__main__":
    import json

    print(json.dumps(layout(), indent=1))
