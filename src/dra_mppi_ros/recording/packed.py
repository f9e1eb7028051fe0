"""The codec with a third backend whose "message classes" return the ROS 1 serialised bytes directly.

Why: recording ``dra_mppi_ros/AgentArray`` (tens of agents, every step, several topics) was a quarter of a
headless run's CPU: the codec built seven rosbags objects per agent (Agent, Pose, Point, Quaternion, Twist,
two Vector3) and rosbags then walked them twice (size, then bytes). Here the codec is unchanged and still
decides every value (:meth:`MessageCodec.agent_array`: ids, types, the yaw of the velocity, zero
covariances, stamps); only its backend differs. :func:`packed_classes` gives, for each ROS type, a
generated function that takes the message's fields by keyword, as the codec calls a class, and returns the
message's ROS 1 bytes; a nested field's value is already its bytes, a ``float64[]`` value is its
little-endian bytes (the ``array`` backend), a time value is the bytes of ``builtin_interfaces/Time``.
So there is no second copy of the message layout: field order and field types are read from the rosbags
type store's definitions (``typestore.fielddefs``, the same ones :meth:`serialize_ros1` uses), and values
come from the one codec. What is written here is only the ROS 1 wire encoding of primitives (little-endian,
``uint32`` length before strings and sequences, no padding), as rosbags' ``serde/ros1.py`` writes it.

Chosen over (a) faster message objects in the codec itself (cached sub-objects would be shared, mutable
genpy messages on the live path, and rosbags would still serialise each object) and over a serialiser fed
straight from an :class:`~dra_mppi_ros.types.AgentSnapshot` (that would restate the codec's value rules).
Used only by :class:`~dra_mppi_ros.recording.writer.RunRecorder`, for every topic it writes;
``test/test_recording_agents_fast.py`` checks its bytes against rosbags' ``serialize_ros1`` of the rosbags
codec's message for many snapshots, and for a type with every other field kind (arrays and sequences of
the other primitives and of strings).
"""

from __future__ import annotations

import struct
from typing import Any, Callable, Dict, List, Tuple

import numpy as np

from dra_mppi_ros.codec import MessageCodec

#: struct codes of the ROS 1 primitives (little-endian, as rosbags' ``serde/primitives.py``).
PRIMITIVES = {
    "bool": "?", "byte": "b", "char": "B", "int8": "b", "uint8": "B", "int16": "h", "uint16": "H",
    "int32": "i", "uint32": "I", "int64": "q", "uint64": "Q", "float32": "f", "float64": "d",
}

_BASE, _NAME, _ARRAY, _SEQUENCE = 1, 2, 3, 4  # rosbags.interfaces.Nodetype values
_LITTLE_F8 = np.dtype("<f8")
_U32 = struct.Struct("<I").pack


def _rosbags_name(name: str) -> str:
    """``"geometry_msgs/Pose"`` -> rosbags' ``"geometry_msgs/msg/Pose"`` (already such a name: unchanged)."""
    package, _, message = name.partition("/")
    return name if message.startswith("msg/") else "%s/msg/%s" % (package, message)


def _base_name(desc: Any) -> str:
    """The primitive's name of a BASE field description (rosbags >= 0.10: ``("string", 0)``; older: ``"string"``)."""
    value = desc[1]
    return value if isinstance(value, str) else value[0]


def float64_bytes(values: np.ndarray) -> bytes:
    """The ``array`` backend: a float64 array -> its little-endian bytes (a ``float64[]`` field's payload)."""
    return np.asarray(values, dtype=_LITTLE_F8).tobytes()


def _fixed_float64(name: str, length: int) -> Callable[[bytes], bytes]:
    size = 8 * length

    def check(value: bytes) -> bytes:
        if len(value) != size:
            raise ValueError("%s: expected %d float64 values, got %d bytes" % (name, length, len(value)))
        return value
    return check


def _float64_sequence(value: bytes) -> bytes:
    return _U32(len(value) // 8) + value


def _string(value: str) -> bytes:
    data = value.encode()
    return _U32(len(data)) + data


def _message_sequence(items: List[bytes]) -> bytes:
    return _U32(len(items)) + b"".join(items)


def _field_encoder(typename: str, field: str, desc: Any) -> Tuple[str, Any]:
    """``("struct", code)`` for a fixed-size primitive, ``("bytes", None)`` for a nested message's bytes,
    ``("call", function)`` for a field whose bytes a function makes from the value."""
    kind = int(desc[0])
    if kind == _BASE:
        base = _base_name(desc)
        if base == "string":
            return "call", _string
        if base in PRIMITIVES:
            return "struct", PRIMITIVES[base]
    elif kind == _NAME:
        return "bytes", None
    elif kind in (_ARRAY, _SEQUENCE):
        sub, length = desc[1]
        sub_kind = int(sub[0])
        if sub_kind == _NAME:
            if kind == _SEQUENCE:
                return "call", _message_sequence
            return "call", lambda items, n=int(length): _fixed_messages(typename, field, items, n)
        name, count = "%s.%s" % (typename, field), (None if kind == _SEQUENCE else int(length))
        if sub_kind == _BASE and _base_name(sub) == "float64":
            return "call", _float64_sequence if count is None else _fixed_float64(name, count)
        if sub_kind == _BASE and _base_name(sub) == "string":
            return "call", lambda items: _counted(name, count, items, b"".join(_string(v) for v in items))
        if sub_kind == _BASE and _base_name(sub) in PRIMITIVES:
            dtype = np.dtype("<" + PRIMITIVES[_base_name(sub)])
            return "call", lambda values: _primitive_array(name, count, values, dtype)
    raise TypeError("packed ROS 1 builder: field %s.%s has an unknown definition %r" % (typename, field, desc))


def _counted(name: str, count: Any, items: Any, payload: bytes) -> bytes:
    """``payload`` of ``items`` with the uint32 length of a sequence (``count`` None), or checked to be an array's
    ``count`` items."""
    if count is None:
        return _U32(len(items)) + payload
    if len(items) != count:
        raise ValueError("%s: expected %d values, got %d" % (name, count, len(items)))
    return payload


def _primitive_array(name: str, count: Any, values: Any, dtype: np.dtype) -> bytes:
    """An array or sequence of a primitive other than float64 (values as given to a rosbags class)."""
    array = np.asarray(values, dtype=dtype).reshape(-1)
    return _counted(name, count, array, array.tobytes())


def _fixed_messages(typename: str, field: str, items: List[bytes], length: int) -> bytes:
    if len(items) != length:
        raise ValueError("%s.%s: expected %d messages, got %d" % (typename, field, length, len(items)))
    return b"".join(items)


def _builder(typestore: Any, typename: str) -> Callable[..., bytes]:
    """A function ``f(**fields) -> bytes`` (all fields required, by keyword) for rosbags type ``typename``."""
    fields = [(name, desc) for name, desc in typestore.fielddefs[typename][1]
              if name != "structure_needs_at_least_one_member"]
    names = [name for name, _ in fields]
    namespace: Dict[str, Any] = {}
    parts: List[str] = []
    run: List[Tuple[str, str]] = []  # consecutive fixed-size primitives, packed by one struct

    def flush() -> None:
        if run:
            key = "_s%d" % len(namespace)
            namespace[key] = struct.Struct("<" + "".join(code for _, code in run)).pack
            parts.append("%s(%s)" % (key, ", ".join(arg for arg, _ in run)))
            del run[:]

    for name, desc in fields:
        how, what = _field_encoder(typename, name, desc)
        if how == "struct":
            run.append((name, what))
            continue
        flush()
        if how == "bytes":
            parts.append(name)
        else:
            key = "_f%d" % len(namespace)
            namespace[key] = what
            parts.append("%s(%s)" % (key, name))
    flush()
    # Keyword-only parameters named as the fields: a missing or unknown field raises TypeError, as with a
    # rosbags class (field names are identifiers there too; helpers are named _s<n>/_f<n>, no field's name).
    body = ("b''.join((%s,))" % ", ".join(parts)) if len(parts) > 1 else (parts[0] if parts else "b''")
    source = "def build(%s):\n    return %s\n" % (("*, " + ", ".join(names)) if names else "", body)
    exec(compile(source, "<packed %s>" % typename, "exec"), namespace)  # noqa: S102 - code from the type store
    build = namespace["build"]
    build.__name__ = build.__qualname__ = typename.rpartition("/")[2]
    return build


def packed_classes(typestore: Any) -> Callable[[str], Callable[..., bytes]]:
    """``class_of("geometry_msgs/Pose")``: the packed builder of that type (made once per name)."""
    cache: Dict[str, Callable[..., bytes]] = {}

    def class_of(name: str) -> Callable[..., bytes]:
        typename = _rosbags_name(name)
        built = cache.get(typename)
        if built is None:
            built = cache[typename] = _builder(typestore, typename)
        return built
    return class_of


class PackedCodec(MessageCodec):
    """The codec whose messages are their ROS 1 bytes (``bytes``), from ``typestore``'s definitions."""

    def __init__(self, typestore: Any) -> None:
        self.store = typestore
        classes = packed_classes(typestore)
        time_class = classes("builtin_interfaces/Time")
        super().__init__(classes, lambda sec, nanosec: time_class(sec=sec, nanosec=nanosec), float64_bytes)
