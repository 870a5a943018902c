"""Decode CDR messages of any type from the ``ros2msg`` definition a bag stores as its schema.

A schema is the type's ``.msg`` text and then each dependency's, each after a line of 80 ``=``
and ``MSG: pkg/Type`` (``schemas.msg_definition``, as rosbag2 writes it). ``decoder(type_name,
text)`` parses it (bounded: ``MAX_TEXT`` characters, ``MAX_TYPES`` types, ``MAX_DEPTH`` levels
of nesting, no cycle) and gives ``data -> message``: plain CDR (XCDR1, either byte order,
4-byte encapsulation header) into a dataclass per type (slots; the class has ``__msgtype__`` =
``pkg/msg/Type``), with ``bool``/``int``/``float``/``str`` fields, ``byte``/``char`` as ``int``
(as ``rosbags``; rclpy gives a 1-byte ``bytes`` for ``byte``) and arrays and sequences as
tuples. Nothing is imported for a type: a name in a bag only names a dataclass made here.

A message that does not fit its definition (a length or count past the end of the data, a
string that is not UTF-8 or has no NUL) raises ValueError; bytes after its end are ignored, as
rclpy does. Every count (a sequence's, and a fixed array's of strings or messages) is checked
against the bytes left at one byte an element at least, so decoding takes time linear in the
data; the objects of a sequence of tiny messages can take ~100 times the bytes they come from.
"""
from __future__ import annotations

import dataclasses
import functools
import keyword
import re
import struct

__all__ = ["decoder", "MAX_DEPTH", "MAX_TEXT", "MAX_TYPES"]

MAX_TYPES = 200  # definitions in one schema (sensor_msgs/JointState has 4)
MAX_TEXT = 256 * 1024  # characters of one schema (diagnostic_msgs/DiagnosticArray: ~4 000)
MAX_DEPTH = 32  # nesting of message fields
_PRIMITIVES = {"bool": "?", "byte": "B", "char": "B", "int8": "b", "uint8": "B", "int16": "h",
               "uint16": "H", "int32": "i", "uint32": "I", "int64": "q", "uint64": "Q",
               "float32": "f", "float64": "d"}
_DELIMITER = re.compile(r"^={80}\s*$", re.MULTILINE)
_NAME = r"[A-Za-z][A-Za-z0-9_]*"
_TYPE = re.compile(rf"({_NAME})/(?:msg/)?({_NAME})")
_FIELD = re.compile(rf"^((?:{_NAME}/)?{_NAME})(<=\d+)?(?:\[(<=)?(\d*)\])?$")
_SEQ = -1  # count of a sequence: read from the data
_RUN, _ARRAY, _STRING, _MESSAGE = range(4)  # steps of a decoder's plan


def _split(text: str, type_name: str) -> dict[str, str]:
    """``{pkg/Type: .msg text}`` of a schema, the first entry the type itself."""
    match = _TYPE.fullmatch(type_name)
    if match is None:
        raise ValueError(f"type name {type_name[:80]!r} is not pkg/msg/Type")
    parts = _DELIMITER.split(text)
    if len(parts) > MAX_TYPES:
        raise ValueError(f"more than {MAX_TYPES} definitions in the schema")
    out = {f"{match[1]}/{match[2]}": parts[0]}
    for part in parts[1:]:
        head, _, body = part.lstrip("\n").partition("\n")
        dep = _TYPE.fullmatch(head.removeprefix("MSG:").strip())
        if not head.startswith("MSG:") or dep is None:
            raise ValueError(f"a definition starts with {head[:80]!r}, not 'MSG: pkg/Type'")
        out.setdefault(f"{dep[1]}/{dep[2]}", body)
    return out


def _fields(text: str, pkg: str) -> list[tuple[str, str, int | None]]:
    """``(name, base type, count)`` per field of one ``.msg`` text (constants and comments
    left out; count None: one value, ``_SEQ``: a sequence, n: an array of n)."""
    out = []
    for line in text.splitlines():
        tokens = line.split("#", 1)[0].split()
        if not tokens:
            continue
        if len(tokens) < 2 or "=" in tokens[1] or len(tokens) > 2 and tokens[2][0] == "=":
            if len(tokens) >= 2:
                continue  # a constant
            raise ValueError(f"cannot parse the line {line.strip()[:80]!r}")
        match = _FIELD.fullmatch(tokens[0])
        if match is None or not re.fullmatch(_NAME, tokens[1]):
            raise ValueError(f"cannot parse the field {' '.join(tokens[:2])[:80]!r}")
        base, _, bounded, size = match.groups()
        if base == "wstring":
            raise ValueError("wstring fields are not supported")
        if base not in _PRIMITIVES and base != "string":
            base = base.replace("/msg/", "/") if "/" in base else f"{pkg}/{base}"
        count = None if "[" not in tokens[0] else _SEQ if bounded or not size else int(size)
        name = tokens[1] + "_" if keyword.iskeyword(tokens[1]) else tokens[1]
        out.append((name, base, count))
    return out


class _Reader:
    """Cursor over one message: ``p`` is the byte offset in ``data`` (alignment counts from
    the end of the 4-byte encapsulation header)."""

    __slots__ = ("data", "p", "e", "big")

    def __init__(self, data: bytes):
        if len(data) < 4 or data[0] != 0 or data[1] not in (0, 1):
            raise ValueError("not plain CDR (bad encapsulation header)")
        self.data, self.p, self.big = data, 4, 1 - data[1]
        self.e = ">" if self.big else "<"

    def count(self, least: int) -> int:
        """A sequence length (uint32), checked to fit in what is left at ``least`` bytes an
        element."""
        n = self.run(_U32[self.big])[0]
        if n * least > len(self.data) - self.p:
            raise ValueError(f"a sequence of {n} elements runs past the end of the data")
        return n

    def run(self, layout) -> tuple:
        """The values of a run of primitives (``_run``), laid out from the current offset
        (struct.error past the end of the data)."""
        fmt = layout[(self.p - 4) % 8]
        values = fmt.unpack_from(self.data, self.p)
        self.p += fmt.size
        return values

    def array(self, code: str, n: int) -> tuple:
        """``n`` primitives of struct code ``code`` (aligned to their size; no padding for
        none)."""
        if not n:
            return ()
        size = struct.calcsize(code)
        start = self.p + (4 - self.p) % size
        end = start + n * size
        if end > len(self.data):
            raise ValueError(f"an array of {n} elements runs past the end of the data")
        self.p = end
        return struct.unpack_from(f"{self.e}{n}{code}", self.data, start)

    def string(self) -> str:
        n = self.count(1)
        end = self.p + n
        if n == 0 or self.data[end - 1] != 0:
            raise ValueError("a string without its NUL")
        self.p = end
        try:
            return self.data[end - n:end - 1].decode()
        except UnicodeDecodeError:
            raise ValueError("a string is not UTF-8") from None


@functools.cache
def _run(e: str, codes: str) -> tuple[struct.Struct, ...]:
    """Structs for consecutive primitives ``codes`` (one struct code each), one per offset
    modulo 8 at which the run starts: each value aligned to its size, as CDR lays them out."""
    out = []
    for start in range(8):
        fmt, pos = e, start
        for code in codes:
            size = struct.calcsize(code)
            pad = -pos % size
            fmt += f"{pad}x{code}" if pad else code
            pos += pad + size
        out.append(struct.Struct(fmt))
    return tuple(out)


_U32 = (_run("<", "I"), _run(">", "I"))


def _compile(types: dict[str, str], name: str, depth: int, building: tuple, made: dict):
    """``read(reader) -> message`` for type ``name`` (``pkg/Type``) of ``types``."""
    if name in made:
        return made[name]
    if name in building or depth > MAX_DEPTH:
        raise ValueError(f"type {name} contains itself or nests more than {MAX_DEPTH} deep")
    if name not in types:
        raise ValueError(f"the schema has no definition of {name}")
    pkg, _, short = name.partition("/")
    fields = _fields(types[name], pkg) or [("structure_needs_at_least_one_member", "uint8",
                                            None)]  # an empty message is one byte in CDR
    plan: list = []  # (kind, arg, count): a run of scalars, strings, primitives, messages
    for _, base, count in fields:
        code = _PRIMITIVES.get(base)
        if code is not None and count is None:
            if plan and plan[-1][0] == _RUN:
                plan[-1] = (_RUN, plan[-1][1] + code, None)
            else:
                plan.append((_RUN, code, None))
        elif code is not None:
            plan.append((_ARRAY, code, count))
        elif base == "string":
            plan.append((_STRING, None, count))
        else:
            plan.append((_MESSAGE, _compile(types, base, depth + 1, building + (name,), made),
                         count))
    plan = [(kind, (_run("<", arg), _run(">", arg)) if kind == _RUN else arg, count)
            for kind, arg, count in plan]
    cls = dataclasses.make_dataclass(short, [f[0] for f in fields], slots=True)
    cls.__msgtype__ = f"{pkg}/msg/{short}"

    def read(r: _Reader):
        values: list = []
        for kind, arg, count in plan:
            if kind == _RUN:
                values += r.run(arg[r.big])
            elif count is None:
                values.append(r.string() if kind == _STRING else arg(r))
            else:
                n = r.count(1) if count == _SEQ else count
                if kind == _ARRAY:
                    values.append(r.array(arg, n))
                else:
                    if n > len(r.data) - r.p:
                        raise ValueError(f"an array of {n} elements runs past the end of the "
                                         f"data")
                    values.append(tuple(r.string() if kind == _STRING else arg(r)
                                        for _ in range(n)))
        return cls(*values)

    made[name] = read
    return read


@functools.lru_cache(maxsize=64)
def decoder(type_name: str, text: str):
    """``data -> message`` for CDR of ``type_name`` (``pkg/msg/Type``) defined by the
    ``ros2msg`` schema ``text``. ValueError if the text does not define the type."""
    if len(text) > MAX_TEXT:
        raise ValueError(f"a schema of {len(text)} characters (at most {MAX_TEXT})")
    types = _split(text, type_name)
    read = _compile(types, next(iter(types)), 0, (), {})

    def decode(data: bytes):
        try:
            return read(_Reader(data))
        except struct.error as exc:
            raise ValueError(f"the data ends before the message does ({exc})") from None
    return decode
