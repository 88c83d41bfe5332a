"""The wire layer: CDR bytes to numpy and back for the graph's messages, without rclpy message objects.

A node publishes the bytes of a message (``Publisher.publish(bytes)``) and takes them raw
(``create_subscription(..., raw=True)``); this module turns the bytes into values and values into bytes.
Building and converting an rclpy message object costs several times more than moving its bytes (the
object's Python-to-C conversion of every field, its deserialization into Python objects).

**Codec.** :func:`codec` builds, once per message type, a decoder and an encoder from the type's
definition (generated Python, straight-line code over ``struct`` and ``numpy.frombuffer``). The encoding is
the one rclpy and Fast DDS use (XCDR1, little endian, the 4-byte encapsulation header; each primitive
aligned to its size, at most 8, counted from the end of that header), with the alignment padding written as
zeros, so equal messages give equal bytes (rclpy's serializer leaves padding as the buffer held it).

**Values.** A decoded message is a *view*: an immutable named tuple per message type with the type's field
names, in which

- a ``builtin_interfaces/Time`` or ``Duration`` is an ``int`` of nanoseconds;
- a message whose fields are all scalars of one numeric type (``geometry_msgs/Vector3``, ``Point``,
  ``Quaternion`` as x, y, z, w; ``std_msgs/ColorRGBA``) is a 1-D numpy array of that type;
- a fixed or variable array of a numeric type is a 1-D numpy array (read-only: a view of the bytes), an
  array of such vector messages a 2-D one (one row each: ``Marker.points`` is (n, 3));
- a string is a ``str``, a scalar a Python number, a sequence of messages a list of their values.

The encoder takes the same form (any sequence for an array), so ``codec(t).encode(codec(t).decode(b)) == b``
for bytes with zero padding.

**Packers.** Most per-tick messages differ from one tick to the next only in a few numeric fields: a
:class:`Packer` holds the bytes of a prototype message and writes just those fields into a copy
(``pack(stamp_ns, position, ...)``), a handful of ``struct.pack_into`` calls.

**Bad bytes.** :meth:`Codec.decode` raises :class:`WireError` for bytes that are not a message of the type
(truncated, another encapsulation, a length past the end); :func:`guard` wraps a subscription callback so
that such a message is dropped, counted and warned about (throttled, naming the topic), never a traceback.
"""

from __future__ import annotations

import collections
import importlib
import math
import struct
import time
from typing import Any, Callable

import numpy as np

#: the encapsulation header: CDR, little endian, no options
HEADER = b"\x00\x01\x00\x00"

#: rosidl basic type -> (struct format, size)
BASIC = {"boolean": ("?", 1), "octet": ("B", 1), "uint8": ("B", 1), "int8": ("b", 1), "char": ("B", 1),
         "int16": ("h", 2), "uint16": ("H", 2), "int32": ("i", 4), "uint32": ("I", 4), "int64": ("q", 8),
         "uint64": ("Q", 8), "float": ("f", 4), "double": ("d", 8)}
#: the numpy dtype of a basic type's arrays
DTYPES = {"boolean": "?", "octet": "u1", "uint8": "u1", "int8": "i1", "char": "u1", "int16": "<i2", "uint16": "<u2",
          "int32": "<i4", "uint32": "<u4", "int64": "<i8", "uint64": "<u8", "float": "<f4", "double": "<f8"}
_FORMATS = {"?": "boolean", "B": "uint8", "b": "int8", "h": "int16", "H": "uint16", "i": "int32", "I": "uint32",
            "q": "int64", "Q": "uint64", "f": "float", "d": "double"}
#: message types that become an int of nanoseconds
TIME_TYPES = ("builtin_interfaces/msg/Time", "builtin_interfaces/msg/Duration")
_NS = 1_000_000_000


class WireError(ValueError):
    """Bytes that are not a CDR message of the expected type (what is wrong and where)."""


# --------------------------------------------------------------------------------------------- definitions
# A field's type, as this module describes it:
#   ("basic", typename)   ("string", bound | None)   ("msg", "pkg/msg/Name")
#   ("array", element, size)   ("seq", element, bound | None)

def _describe(t) -> tuple:
    from rosidl_parser.definition import (AbstractNestedType, AbstractString, AbstractWString, Array, BasicType,
                                          BoundedSequence, BoundedString, NamespacedType)

    if isinstance(t, BasicType):
        if t.typename not in BASIC:
            raise NotImplementedError(f"basic type {t.typename} is not on the wire layer")
        return ("basic", t.typename)
    if isinstance(t, AbstractWString):
        raise NotImplementedError("wstring fields are not on the wire layer (no message of the graph has one)")
    if isinstance(t, AbstractString):
        return ("string", t.maximum_size if isinstance(t, BoundedString) else None)
    if isinstance(t, NamespacedType):
        return ("msg", "/".join([*t.namespaces, t.name]))
    if isinstance(t, AbstractNestedType):
        element = _describe(t.value_type)
        if isinstance(t, Array):
            return ("array", element, t.size)
        return ("seq", element, t.maximum_size if isinstance(t, BoundedSequence) else None)
    raise NotImplementedError(f"field type {t!r}")


def message_class(type_name: str):
    """The Python class of ``pkg/msg/Type`` (ImportError / AttributeError when it is not installed)."""
    pkg, kind, name = type_name.split("/")
    return getattr(importlib.import_module(f"{pkg}.{kind}"), name)


def definition(type_name: str) -> list[tuple[str, tuple]]:
    """[(field name, field type)] of an installed message type, in wire order."""
    cls = message_class(type_name)
    return [(name, _describe(t)) for name, t in zip(cls.get_fields_and_field_types(), cls.SLOT_TYPES)]


def _vector_type(fields) -> str | None:
    """The basic type of a message that is a vector of it (two or more scalars of one numeric type)."""
    kinds = {f[1] for f in fields}
    if len(fields) >= 2 and len(kinds) == 1:
        kind = next(iter(kinds))
        if kind[0] == "basic" and kind[1] not in ("boolean", "char"):
            return kind[1]
    return None


# ------------------------------------------------------------------------------------------- generation
class _Gen:
    """Source of a decoder and an encoder of one type, every nested message inlined except in sequences."""

    def __init__(self, defs: Callable[[str], list]):
        self.defs = defs
        self.env: dict[str, Any] = {"np": np, "WireError": WireError, "_NS": _NS, "_Z": [b"\x00" * k for k in range(8)],
                                    "_U32": struct.Struct("<I")}
        self.n = 0
        self.functions: dict[str, tuple[str, str]] = {}     # type -> (decoder name, encoder name)
        self.views: dict[str, type] = {}

    def name(self, prefix: str) -> str:
        self.n += 1
        return f"{prefix}{self.n}"

    def const(self, value, prefix="_c") -> str:
        n = self.name(prefix)
        self.env[n] = value
        return n

    def view(self, type_name: str) -> type:
        if type_name not in self.views:
            fields = [f for f, _ in self.defs(type_name)]
            self.views[type_name] = collections.namedtuple(type_name.split("/")[-1], fields, rename=True)
        return self.views[type_name]

    # ------------------------------------------------------------------ decode
    def decode_lines(self, kind, out: list[str], ind: str) -> str:
        """Lines (into ``out``) that read a value of ``kind`` at offset ``o`` of ``d``; returns its expression."""
        tag = kind[0]
        if tag == "basic":
            fmt, size = BASIC[kind[1]]
            s = self.const(struct.Struct("<" + fmt), "_s")
            v = self.name("v")
            if size > 1:
                out.append(f"{ind}o += (4 - o) % {size}")
            out.append(f"{ind}{v}, = {s}.unpack_from(d, o); o += {size}")
            return v
        if tag == "string":
            v = self.name("v")
            out += [f"{ind}o += (4 - o) % 4",
                    f"{ind}n, = _U32.unpack_from(d, o); o += 4",
                    f"{ind}if o + n > len(d): raise WireError(f'a string of {{n}} bytes at byte {{o}} is past the "
                    f"end ({{len(d)}} bytes)')",
                    f"{ind}{v} = d[o:o + n - 1].decode() if n else ''; o += n"]
            return v
        if tag == "msg":
            name = kind[1]
            fields = self.defs(name)
            if name in TIME_TYPES:
                s = self.const(struct.Struct("<iI"), "_s")
                v = self.name("v")
                out += [f"{ind}o += (4 - o) % 4", f"{ind}{v}, n = {s}.unpack_from(d, o); o += 8",
                        f"{ind}{v} = {v} * _NS + n"]
                return v
            vt = _vector_type(fields)
            if vt is not None:
                return self._array_lines(vt, str(len(fields)), out, ind)
            parts = [self.decode_lines(k, out, ind) for _, k in fields]
            cls = self.const(self.view(name), "_V")
            v = self.name("v")
            out.append(f"{ind}{v} = {cls}({', '.join(parts)})")
            return v
        if tag in ("array", "seq"):
            element = kind[1]
            if tag == "array":
                count = str(kind[2])
            else:
                count = self.name("m")
                out += [f"{ind}o += (4 - o) % 4", f"{ind}{count}, = _U32.unpack_from(d, o); o += 4"]
                if kind[2] is not None:
                    out.append(f"{ind}if {count} > {kind[2]}: raise WireError(f'{{{count}}} elements at byte {{o}} "
                               f"for a sequence of at most {kind[2]}')")
            if element[0] == "basic":
                return self._array_lines(element[1], count, out, ind)
            vt = _vector_type(self.defs(element[1])) if element[0] == "msg" and element[1] not in TIME_TYPES else None
            if vt is not None:           # vectors (Point, ColorRGBA, ...): one (n, k) array
                k = len(self.defs(element[1]))
                flat = self._array_lines(vt, f"{count} * {k}", out, ind)
                v = self.name("v")
                out.append(f"{ind}{v} = {flat}.reshape(-1, {k})")
                return v
            if tag == "seq":
                out.append(f"{ind}if {count} > len(d) - o: raise WireError(f'{{{count}}} elements at byte {{o}} "
                           f"are past the end ({{len(d)}} bytes)')")
            fn = self.decoder_function(element)
            v = self.name("v")
            out += [f"{ind}{v} = []", f"{ind}for _ in range({count}):", f"{ind}    x, o = {fn}(d, o)",
                    f"{ind}    {v}.append(x)"]
            return v
        raise NotImplementedError(kind)

    def _array_lines(self, basic: str, count: str, out: list[str], ind: str) -> str:
        fmt, size = BASIC[basic]
        dt = self.const(np.dtype(DTYPES[basic]), "_dt")
        v = self.name("v")
        if size > 1:
            out.append(f"{ind}o += (4 - o) % {size}")
        out += [f"{ind}if o + {count} * {size} > len(d): raise WireError(f'{{{count}}} elements of {size} byte(s) "
                f"at byte {{o}} are past the end ({{len(d)}} bytes)')",
                f"{ind}{v} = np.frombuffer(d, {dt}, {count}, o); o += {count} * {size}"]
        return v

    def decoder_function(self, kind) -> str:
        """The name of a generated function (d, o) -> (value, o) for an element of a sequence."""
        key = repr(kind)
        if key not in self.functions:
            fn = self.name("_dec")
            self.functions[key] = (fn, "")
            lines = [f"def {fn}(d, o):"]
            v = self.decode_lines(kind, lines, "    ")
            lines.append(f"    return {v}, o")
            exec("\n".join(lines), self.env)
        return self.functions[key][0]

    # ------------------------------------------------------------------ encode
    def encode_lines(self, kind, value: str, out: list[str], ind: str) -> None:
        """Lines that append ``value`` (an expression) of ``kind`` to the bytearray ``b``."""
        tag = kind[0]
        if tag == "basic":
            fmt, size = BASIC[kind[1]]
            s = self.const(struct.Struct("<" + fmt), "_s")
            if size > 1:
                out.append(f"{ind}b += _Z[(4 - len(b)) % {size}]")
            out.append(f"{ind}b += {s}.pack({value})")
            return
        if tag == "string":
            v = self.name("x")
            out += [f"{ind}{v} = {value}.encode()"]
            if kind[1] is not None:
                out.append(f"{ind}if len({v}) > {kind[1]}: raise ValueError(f'a string of {{len({v})}} bytes for "
                           f"a bound of {kind[1]}')")
            out += [f"{ind}b += _Z[(4 - len(b)) % 4]", f"{ind}b += _U32.pack(len({v}) + 1)",
                    f"{ind}b += {v}", f"{ind}b.append(0)"]
            return
        if tag == "msg":
            name = kind[1]
            fields = self.defs(name)
            if name in TIME_TYPES:
                s = self.const(struct.Struct("<iI"), "_s")
                out += [f"{ind}b += _Z[(4 - len(b)) % 4]", f"{ind}b += {s}.pack(*divmod(int({value}), _NS))"]
                return
            vt = _vector_type(fields)
            if vt is not None:
                self._array_encode(vt, len(fields), value, out, ind)
                return
            v = self.name("x")
            out.append(f"{ind}{v} = {value}")
            for i, (_, k) in enumerate(fields):
                self.encode_lines(k, f"{v}[{i}]", out, ind)
            return
        if tag in ("array", "seq"):
            element = kind[1]
            v = self.name("x")
            out.append(f"{ind}{v} = {value}")
            if tag == "seq":
                if kind[2] is not None:
                    out.append(f"{ind}if len({v}) > {kind[2]}: raise ValueError(f'{{len({v})}} elements for a "
                               f"sequence of at most {kind[2]}')")
                out += [f"{ind}b += _Z[(4 - len(b)) % 4]", f"{ind}b += _U32.pack(len({v}))"]
            if element[0] == "basic":
                self._array_encode(element[1], kind[2] if tag == "array" else None, v, out, ind)
                return
            vt = _vector_type(self.defs(element[1])) if element[0] == "msg" and element[1] not in TIME_TYPES else None
            if vt is not None:           # vectors: any (n, k) array-like, written at once
                k = len(self.defs(element[1]))
                a = self.name("a")
                dt = self.const(np.dtype(DTYPES[vt]), "_dt")
                width = BASIC[vt][1]
                out.append(f"{ind}{a} = np.asarray({v}, {dt}).reshape(-1, {k}) if len({v}) else "
                           f"np.zeros((0, {k}), {dt})")
                if tag == "array":
                    out.append(f"{ind}if len({a}) != {kind[2]}: raise ValueError(f'{{len({a})}} elements for an "
                               f"array of {kind[2]}')")
                else:
                    out.append(f"{ind}if len({a}) != len({v}): raise ValueError('a sequence of vectors of {k} numbers "
                               f"each is expected')")
                out += [f"{ind}if len({a}): b += _Z[(4 - len(b)) % {width}]", f"{ind}b += {a}.tobytes()"]
                return
            if tag == "array":
                out.append(f"{ind}if len({v}) != {kind[2]}: raise ValueError(f'{{len({v})}} elements for an array "
                           f"of {kind[2]}')")
            e = self.name("e")
            out.append(f"{ind}for {e} in {v}:")
            self.encode_lines(element, e, out, ind + "    ")
            return
        raise NotImplementedError(kind)

    def _array_encode(self, basic: str, size: int | None, value: str, out: list[str], ind: str) -> None:
        fmt, width = BASIC[basic]
        dt = self.const(np.dtype(DTYPES[basic]), "_dt")
        a = self.name("a")
        out.append(f"{ind}{a} = np.asarray({value}, {dt})")
        if size is not None:
            out.append(f"{ind}if {a}.shape != ({size},): raise ValueError(f'{{{a}.size}} elements for an array of "
                       f"{size}')")
        else:
            out.append(f"{ind}if {a}.ndim != 1: raise ValueError('a sequence of numbers must be one-dimensional')")
        if width > 1:
            out.append(f"{ind}if {a}.size: b += _Z[(4 - len(b)) % {width}]")
        out.append(f"{ind}b += {a}.tobytes()")


class Codec:
    """The decoder and encoder of one message type (:func:`codec`)."""

    def __init__(self, type_name: str, gen: _Gen):
        self.type_name = type_name
        self.fields = gen.defs(type_name)
        self.view = gen.view(type_name)
        self._default = None
        kind = ("msg", type_name)
        lines = ["def decode(d):",
                 "    if len(d) < 4 or d[0:2] != b'\\x00\\x01':",
                 "        raise WireError(f'not little-endian CDR: the encapsulation header is {bytes(d[0:4])!r}, "
                 "expected 00 01 00 00' if len(d) >= 4 else f'{len(d)} bytes: too short for a message')",
                 "    o = 4",
                 "    try:"]
        v = gen.decode_lines(kind, lines, "        ")
        lines += ["    except WireError:", "        raise",
                  "    except Exception as exc:",
                  f"        raise WireError(f'not a {type_name} ({{len(d)}} bytes): truncated or malformed after "
                  f"byte {{o}} ({{exc}})') from None",
                  f"    return {v}"]
        env = gen.env
        exec("\n".join(lines), env)
        self._decode = env.pop("decode")
        lines = ["def encode(x):", "    b = bytearray(_HDR)"]
        env["_HDR"] = HEADER
        gen.encode_lines(kind, "x", lines, "    ")
        lines.append("    return bytes(b)")
        exec("\n".join(lines), env)
        self._encode = env.pop("encode")

    def decode(self, data) -> Any:
        """The view of ``data`` (CDR bytes of this type); WireError if they are not such a message."""
        return self._decode(data)

    def encode(self, value) -> bytes:
        """The CDR bytes of ``value`` (a view of this type, or a named tuple / sequence in its field order),
        padding zeroed; ValueError for a value that does not fit the type (an array of the wrong size, a
        string or sequence past its bound)."""
        return self._encode(value)

    def make(self, **fields):
        """A view of this type: the given fields, every other at its default (the definition's default values;
        else zeros, empty strings and sequences, zero-filled arrays)."""
        if self._default is None:
            self._default = view_of(message_class(self.type_name)())
        return self._default._replace(**fields) if fields else self._default

    def packer(self, *paths: str, **fixed) -> "Packer":
        """A :class:`Packer` of this type that writes the fields ``paths`` (dotted, e.g. ``"header.stamp"``,
        ``"pose.pose.position"``) into the bytes of a prototype: :meth:`make` with ``fixed`` (dotted paths
        given with ``__``: ``header__frame_id="world"``)."""
        proto = self.make()
        for key, value in fixed.items():
            proto = _set_path(proto, key.split("__"), value)
        return Packer(self, proto, paths)


def _set_path(view, path: list[str], value):
    if len(path) == 1:
        return view._replace(**{path[0]: value})
    return view._replace(**{path[0]: _set_path(getattr(view, path[0]), path[1:], value)})


class Packer:
    """The bytes of one prototype message with a few numeric fields written in per message.

    ``pack(v1, v2, ...)`` returns the bytes of the prototype with its field ``paths[i]`` set to ``vi``: an int of
    nanoseconds for a Time, a sequence of the right length for a vector message (Vector3, Point, Quaternion as
    x, y, z, w) or a fixed array, a number for a scalar. Those fields must keep their size in every message:
    strings and sequences are the prototype's (use :meth:`Codec.encode` for messages whose strings change)."""

    def __init__(self, codec: Codec, proto, paths):
        self.codec, self.paths = codec, tuple(paths)
        self.template = codec.encode(proto)
        offsets = layout(codec.type_name, proto)
        env = {"_T": self.template, "_NS": _NS, "np": np}
        args, lines = [], []
        for i, p in enumerate(self.paths):
            if p not in offsets:
                raise KeyError(f"{codec.type_name} has no fixed-size numeric field {p!r} (fields: "
                               f"{', '.join(sorted(offsets))})")
            off, fmt, kind = offsets[p]
            a = f"a{i}"
            args.append(a)
            if kind == "vector":          # written as the bytes of a numpy array: a fifth of pack_into(*a)
                env[f"_d{i}"] = np.dtype(DTYPES[_FORMATS[fmt.lstrip("0123456789")]])
                size = struct.calcsize("<" + fmt)
                lines += [f"    x = np.asarray({a}, _d{i}).tobytes()",
                          f"    if len(x) != {size}: raise ValueError(f'{{{a}!r}}: not {size} bytes for {p}')",
                          f"    b[{off}:{off + size}] = x"]
                continue
            env[f"_p{i}"] = struct.Struct("<" + fmt).pack_into
            if kind == "time":
                lines.append(f"    _p{i}(b, {off}, *divmod(int({a}), _NS))")
            else:
                lines.append(f"    _p{i}(b, {off}, {a})")
        src = "\n".join([f"def pack({', '.join(args)}):", "    b = bytearray(_T)", *lines, "    return bytes(b)"])
        exec(src, env)
        self.pack = env["pack"]


def layout(type_name: str, value) -> dict[str, tuple[int, str, str]]:
    """{dotted path: (byte offset, struct format, "time" | "scalar" | "vector")} of every numeric field of
    ``value`` (a view of ``type_name``) that is not a sequence, as the encoder lays it out (offsets from the
    start of the bytes, the encapsulation header included); elements of arrays and sequences by index
    (``markers.3.pose.position``: for this value's lengths)."""
    out: dict[str, tuple[int, str, str]] = {}

    def align(o, a):
        return o + (4 - o) % a

    def walk(kind, v, o, path):
        tag = kind[0]
        if tag == "basic":
            fmt, size = BASIC[kind[1]]
            o = align(o, size)
            out[path] = (o, fmt, "scalar")
            return o + size
        if tag == "string":
            return align(o, 4) + 4 + len(v.encode()) + 1
        if tag == "msg":
            fields = _GEN.defs(kind[1])
            if kind[1] in TIME_TYPES:
                o = align(o, 4)
                out[path] = (o, "iI", "time")
                return o + 8
            vt = _vector_type(fields)
            if vt is not None:
                fmt, size = BASIC[vt]
                o = align(o, size)
                out[path] = (o, f"{len(fields)}{fmt}", "vector")
                for j, (f, _) in enumerate(fields):
                    out[f"{path}.{f}"] = (o + j * size, fmt, "scalar")
                return o + len(fields) * size
            for (f, k), x in zip(fields, v):
                o = walk(k, x, o, f"{path}.{f}" if path else f)
            return o
        element = kind[1]
        n = len(v)
        if tag == "seq":
            o = align(o, 4) + 4
        if element[0] == "basic":
            fmt, size = BASIC[element[1]]
            if n:
                o = align(o, size)
            if tag == "array":
                out[path] = (o, f"{n}{fmt}", "vector")
            return o + n * size
        for j, x in enumerate(v):
            o = walk(element, x, o, f"{path}.{j}")
        return o

    walk(("msg", type_name), value, 4, "")
    return out


_GEN = _Gen(lambda t: _definitions(t))
_DEFS: dict[str, list] = {}
_CODECS: dict[str, Codec] = {}


def _definitions(type_name: str) -> list:
    if type_name not in _DEFS:
        _DEFS[type_name] = definition(type_name)
    return _DEFS[type_name]


def codec(type_name: str) -> Codec:
    """The codec of ``pkg/msg/Type`` (built on first use from the installed definition, then kept)."""
    c = _CODECS.get(type_name)
    if c is None:
        c = _CODECS[type_name] = Codec(type_name, _GEN)
    return c


#: .msg primitive type -> rosidl basic type (the names the installed definitions use)
_MSG_BASIC = {"bool": "boolean", "byte": "octet", "char": "char", "float32": "float", "float64": "double",
              **{t: t for t in ("int8", "uint8", "int16", "uint16", "int32", "uint32", "int64", "uint64")}}


class Schema:
    """Codecs built from a ``ros2msg`` schema text, as an MCAP bag stores it with each channel: the type's
    .msg text, then every type it uses after a line of '=' and ``MSG: pkg/msg/Type`` (or ``pkg/Type``). A
    bag recorded before a message changed decodes with the definition it was recorded with, not the
    installed one. ``constants[type]`` maps each constant of a type to its value."""

    def __init__(self, type_name: str, text: str):
        from rosidl_adapter.parser import InvalidSpecification, parse_message_string

        parts = text.split("\n" + "=" * 80 + "\n")
        sections = [(type_name, parts[0])]
        for part in parts[1:]:
            head, _, body = part.partition("\n")
            if not head.startswith("MSG: "):
                raise WireError(f"schema of {type_name}: a section starts with {head[:60]!r}, not 'MSG: pkg/Type'")
            names = head[5:].strip().split("/")
            sections.append((f"{names[0]}/msg/{names[-1]}", body))
        self.defs: dict[str, list] = {}
        self.constants: dict[str, dict] = {}
        for name, body in sections:
            pkg, _, short = name.split("/")
            try:
                spec = parse_message_string(pkg, short, body)
            except (InvalidSpecification, ValueError) as exc:
                raise WireError(f"schema of {type_name}: {name} does not parse ({exc})") from None
            self.defs[name] = [(f.name, _spec_kind(f.type, name)) for f in spec.fields]
            self.constants[name] = {c.name: c.value for c in spec.constants}
        self.type_name = type_name
        self._gen = _Gen(self._definition)
        self.codec = Codec(type_name, self._gen)

    def _definition(self, name: str) -> list:
        if name not in self.defs:
            if name in TIME_TYPES:          # rosbag2 leaves the builtin types out of some schemas
                return definition(name)
            raise WireError(f"schema of {self.type_name}: it uses {name} but does not define it")
        return self.defs[name]


class Migration:
    """Messages recorded with ``schema`` (an older definition of a type) re-encoded in the installed definition
    of that type: each field by its name, converted where its type changed between numeric kinds; a field the
    installed definition added gets its default, one it dropped is left out (``added`` and ``dropped`` list
    them, as dotted paths). ``identical``: the two definitions are the same (the bytes pass unchanged)."""

    def __init__(self, schema: Schema):
        self.schema, self.type_name = schema, schema.type_name
        self.added: list[str] = []
        self.dropped: list[str] = []
        self.identical = self._same(self.type_name, set())
        if not self.identical:
            self.codec = codec(self.type_name)
            self._diff(("msg", self.type_name), ("msg", self.type_name), "")

    def _same(self, name: str, seen: set) -> bool:
        if name in seen or name in TIME_TYPES:
            return True
        seen.add(name)
        src = self.schema.defs.get(name)
        if src != _definitions(name):
            return False
        return all(self._same(k[1], seen) for k in _kinds(src) if k[0] == "msg")

    def _diff(self, src, dst, path: str) -> None:
        if src[0] == "msg" and dst[0] == "msg" and src[1] not in TIME_TYPES:
            a = dict(self.schema._definition(src[1]))
            b = dict(_definitions(dst[1]))
            self.added += [f"{path}{f}" for f in b if f not in a]
            self.dropped += [f"{path}{f}" for f in a if f not in b]
            for f in a.keys() & b.keys():
                self._diff(a[f], b[f], f"{path}{f}.")

    def __call__(self, data: bytes) -> bytes:
        """The installed type's bytes of ``data`` (recorded with the schema); WireError if they do not decode."""
        if self.identical:
            return data
        value = self.schema.codec.decode(data)
        return self.codec.encode(self._convert(value, ("msg", self.type_name), ("msg", self.type_name),
                                               self.codec.make()))

    def _convert(self, v, src, dst, default):
        if src == dst and all(k[0] != "msg" or self._same(k[1], set()) for k in _kinds([("", src)])):
            return v
        if src[0] == dst[0] == "string":
            return v
        if src[0] == "msg" and dst[0] == "msg":
            if dst[1] in TIME_TYPES or _vector_type(_definitions(dst[1])) is not None:
                return v if src[0] == dst[0] and src[1] == dst[1] else default
            a = dict(self.schema._definition(src[1]))
            b = _definitions(dst[1])
            return type(default)(*(self._convert(getattr(v, f), a[f], k, getattr(default, f)) if f in a
                                   else getattr(default, f) for f, k in b))
        if src[0] == dst[0] == "basic":
            return type(default)(v) if not isinstance(default, np.generic) else v
        if src[0] in ("array", "seq") and dst[0] in ("array", "seq") and src[1][0] == dst[1][0] == "basic":
            out = np.asarray(v, DTYPES[dst[1][1]])
            if dst[0] == "array" and out.size != dst[2]:
                return default
            return out
        if src[0] == "seq" and dst[0] == "seq" and src[1][0] == dst[1][0] == "msg":
            element = codec(dst[1][1]).make() if dst[1][1] not in TIME_TYPES else 0
            return [self._convert(x, src[1], dst[1], element) for x in v]
        return default                                 # a type that changed beyond a conversion: its default


def _kinds(fields):
    """The field kinds of a definition, with the elements of its arrays and sequences."""
    for _, k in fields:
        while k[0] in ("array", "seq"):
            k = k[1]
        yield k


def _spec_kind(t, where: str) -> tuple:
    """A rosidl_adapter field type as this module describes it (see _describe)."""
    if t.is_primitive_type():
        if t.type == "string":
            element = ("string", t.string_upper_bound)
        elif t.type in _MSG_BASIC:
            element = ("basic", _MSG_BASIC[t.type])
        else:
            raise WireError(f"{where}: a {t.type} field is not on the wire layer")
    else:
        element = ("msg", f"{t.pkg_name}/msg/{t.type}")
    if not t.is_array:
        return element
    if t.array_size is not None and not t.is_upper_bound:
        return ("array", element, t.array_size)
    return ("seq", element, t.array_size if t.is_upper_bound else None)


def view_of(msg):
    """The view of an rclpy message object (what :meth:`Codec.decode` of its bytes gives)."""
    t = type(msg)
    return _view_of(("msg", f"{t.__module__.split('.')[0]}/msg/{t.__name__}"), msg)


def _view_of(kind, v):
    tag = kind[0]
    if tag == "msg":
        if kind[1] in TIME_TYPES:
            return v.sec * _NS + v.nanosec
        fields = _GEN.defs(kind[1])
        vt = _vector_type(fields)
        if vt is not None:
            return np.array([getattr(v, f) for f, _ in fields], DTYPES[vt])
        return _GEN.view(kind[1])(*(_view_of(k, getattr(v, f)) for f, k in fields))
    if tag in ("array", "seq"):
        element = kind[1]
        if element[0] == "basic":
            return np.asarray(v if not isinstance(v, (bytes, bytearray)) else list(v), DTYPES[element[1]])
        values = [_view_of(element, x) for x in v]
        if element[1] not in TIME_TYPES:
            fields = _GEN.defs(element[1])
            vt = _vector_type(fields)
            if vt is not None:
                return np.array(values, DTYPES[vt]).reshape(-1, len(fields))
        return values
    return v


def encode_message(msg) -> bytes:
    """The CDR bytes, padding zeroed, of an rclpy message object."""
    return codec(_type_name(type(msg))).encode(view_of(msg))


def _type_name(cls) -> str:
    return f"{cls.__module__.split('.')[0]}/msg/{cls.__name__}"


def guard(node, topic: str, type_name: str, callback: Callable[[Any], None]) -> Callable[[bytes], None]:
    """A raw-subscription callback of ``node`` on ``topic``: decodes the bytes and calls ``callback`` with the
    view; bytes that do not decode are dropped, counted (``node.wire_rejected[topic]``) and said in a warning
    at most once a second, with the count and what was wrong."""
    decode = codec(type_name).decode
    counts = node.__dict__.setdefault("wire_rejected", {})
    counts.setdefault(topic, 0)
    logger = node.get_logger()
    said = [-math.inf]          # when this topic's last warning went out (rclpy throttles per line, not per topic)

    def on_bytes(data: bytes) -> None:
        try:
            value = decode(data)
        except WireError as exc:
            counts[topic] += 1
            if time.monotonic() - said[0] >= 1.0:
                said[0] = time.monotonic()
                logger.warn(f"{topic}: a malformed message dropped ({counts[topic]} so far on this topic): {exc}")
            return
        callback(value)

    return on_bytes
