"""CDR serialization of any ROS 2 message with zeroed alignment padding, so that equal messages give equal bytes.

rclpy's serializer (Fast CDR through the rmw) skips the padding bytes before an aligned field without
writing them, so they hold whatever the buffer held: two runs that publish equal messages record different
payloads wherever a field follows a string (the standard TransformStamped and Marker do; the project's
own messages keep their strings last for this reason). :func:`serialize` writes the same encoding (XCDR1,
little endian, the 4-byte encapsulation header; each primitive aligned to its size, at most 8, counted
from the end of that header) with the padding set to 0; a publisher sends the bytes as they are
(``Publisher.publish(bytes)``). The writer of each message type is built once from its rosidl
introspection (``SLOT_TYPES``) and kept. test/test_cdr.py checks it against rclpy's serializer and two
independent readers.
"""

from __future__ import annotations

import struct

import numpy as np
from rosidl_parser.definition import AbstractNestedType, AbstractString, AbstractWString, Array, BasicType, \
    NamespacedType

_HEADER = b"\x00\x01\x00\x00"           # CDR_LE, no options

#: rosidl basic type -> (struct format, size)
_BASIC = {"boolean": ("?", 1), "octet": ("B", 1), "uint8": ("B", 1), "int8": ("b", 1), "char": ("B", 1),
          "int16": ("h", 2), "uint16": ("H", 2), "int32": ("i", 4), "uint32": ("I", 4), "int64": ("q", 8),
          "uint64": ("Q", 8), "float": ("f", 4), "double": ("d", 8)}

_writers: dict[type, list] = {}


def serialize(msg) -> bytes:
    """The CDR bytes of ``msg`` (an rclpy message), padding zeroed."""
    buf = bytearray(_HEADER)
    _write_message(buf, msg)
    return bytes(buf)


def _pad(buf: bytearray, align: int) -> None:
    rem = (len(buf) - 4) % align
    if rem:
        buf.extend(b"\x00" * (align - rem))


def _write_message(buf: bytearray, msg) -> None:
    plan = _writers.get(type(msg))
    if plan is None:
        plan = _writers[type(msg)] = [(slot[1:] if slot.startswith("_") else slot, _writer(t))
                                      for slot, t in zip(type(msg).__slots__, type(msg).SLOT_TYPES)]
    for name, write in plan:
        write(buf, getattr(msg, name))


def _write_string(buf: bytearray, value: str) -> None:
    data = value.encode("utf-8")
    _pad(buf, 4)
    buf.extend(struct.pack("<I", len(data) + 1))
    buf.extend(data)
    buf.append(0)


def _writer(t):
    """A function (buf, value) that writes a field of rosidl type ``t``."""
    if isinstance(t, BasicType):
        fmt, size = _BASIC[t.typename]
        packer = struct.Struct("<" + fmt)

        def write_basic(buf, value):
            _pad(buf, size)
            buf.extend(packer.pack(value))
        return write_basic
    if isinstance(t, AbstractWString):
        raise NotImplementedError("wstring fields are not serialized here (no message of the project has one)")
    if isinstance(t, AbstractString):
        return _write_string
    if isinstance(t, NamespacedType):
        return _write_message
    if isinstance(t, AbstractNestedType):
        sized = isinstance(t, Array)
        vt = t.value_type
        if isinstance(vt, BasicType):
            fmt, size = _BASIC[vt.typename]
            dtype = np.dtype("<" + ("u1" if fmt == "?" else fmt))

            def write_basic_seq(buf, values):
                if not sized:
                    _pad(buf, 4)
                    buf.extend(struct.pack("<I", len(values)))
                if len(values):
                    _pad(buf, size)
                    buf.extend(values if isinstance(values, (bytes, bytearray)) else
                               np.asarray(values, dtype=dtype).tobytes())
            return write_basic_seq
        element = _writer(vt)

        def write_seq(buf, values):
            if not sized:
                _pad(buf, 4)
                buf.extend(struct.pack("<I", len(values)))
            for v in values:
                element(buf, v)
        return write_seq
    raise NotImplementedError(f"field type {t!r}")
