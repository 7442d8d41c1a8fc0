"""Message types on both sides of a ROS1 ⇄ ROS 2 conversion, from the recording's own definitions.

Names: rosbags (and so this module) names every type the ROS 2 way (``sensor_msgs/msg/LaserScan``); a ROS1
output spells it ``sensor_msgs/LaserScan``; ``tf/tfMessage`` becomes ``tf2_msgs/msg/TFMessage`` on the way to
ROS 2, the one rename rosbags-convert makes.

Typestores, the two-Header rule: ROS1's ``std_msgs/Header`` has a ``seq`` that ROS 2's lacks. rosbags'
``ros1_to_cdr``/``cdr_to_ros1`` skip (or zero) that ``seq`` themselves and must run on a store whose Header is
ROS 2's; ROS1 definitions and md5sums must be made on a store whose Header is ROS1's. So each definition
gets a wire store (its types with ROS 2's Header: converts bytes, makes ROS 2 definitions and type hashes) and,
for a ROS1 output, a ROS1 store (its types with ROS1's Header and without the bounds ROS1 cannot write).
"""

from __future__ import annotations

import functools
from typing import Any

# rosbags is imported where it is used: importing it costs a run that converts nothing (or a --help) 60 ms.

HEADER = "std_msgs/msg/Header"
RENAMES = {"tf/msg/tfMessage": "tf2_msgs/msg/TFMessage"}  # rosbags-convert's STATIC_MSGTYPE_RENAMES
OLD_HEADER = "roslib/msg/Header"  # ROS before 2011 (ROS1 bags of 2010 define their types with it): today's Header
_HEADER_TEXT = {
    "ros1": "uint32 seq\nbuiltin_interfaces/Time stamp\nstring frame_id",
    "cdr": "builtin_interfaces/Time stamp\nstring frame_id",
}
# Where a type comes from when the recording holds no definition of it (a ROS 2 bag of Humble records none).
FALLBACK = {"ros1": "ros1_noetic", "cdr": "ros2_humble"}  # rosbags.typesys.Stores values

Typesdict = dict[str, Any]
# A field's kind in rosbags' ``fielddefs`` (its Nodetype; checked in tests/io/test_rosbags_contract.py)
_BASE, _NAME, _ARRAY, _SEQUENCE = 1, 2, 3, 4


class TypeProblem(Exception):
    """Why a connection's type cannot be converted (one clause, no trailing period)."""


def ros2_name(msgtype: str) -> str:
    """``pkg/Type`` -> ``pkg/msg/Type``; a name that already has its middle part is kept."""
    parts = msgtype.split("/")
    return f"{parts[0]}/msg/{parts[1]}" if len(parts) == 2 else msgtype


def ros1_name(msgtype: str) -> str:
    """``pkg/msg/Type`` -> ``pkg/Type``."""
    parts = msgtype.split("/")
    return f"{parts[0]}/{parts[2]}" if len(parts) == 3 and parts[1] == "msg" else msgtype


def own_types(msgtype: str, msgdef: str, schema_encoding: str, encoding: str) -> tuple[Typesdict, str]:
    """The types of a connection's definition (its type and every type it uses), and where they came from: ''
    for the recording itself, else the rosbags store used because the recording holds no definition."""
    from rosbags.typesys import get_types_from_idl, get_types_from_msg

    name = ros2_name(msgtype)
    if not msgdef.strip():
        return _fallback_types(name, encoding), FALLBACK[encoding]
    try:
        if schema_encoding == "ros2idl":
            return get_types_from_idl(msgdef), ""
        return _modern_header(get_types_from_msg(msgdef, name)), ""
    except Exception as err:  # rosbags' parsers raise their own kinds; the first line says what
        why = _first_line(err)
        raise TypeProblem(
            "its definition does not parse" + ("" if why.lower().startswith("could not parse") else f" ({why})")
        ) from None


def wire_store(types: Typesdict, name: str, lazy: bool = False) -> Any:
    """A store for converting bytes (and for ROS 2 definitions): ``types`` with ROS 2's Header; ``lazy``: its
    (de)serialisers are generated when first used (a LaserScan spliced by scanbatch needs none)."""
    from rosbags.typesys import Stores, get_typestore

    header = _header("cdr")
    own_header = types.get(HEADER)
    if own_header is not None and _field_names(own_header) not in (_field_names(header), _field_names(_header("ros1"))):
        raise TypeProblem("its std_msgs/Header is neither ROS1's nor ROS 2's")
    store = get_typestore(Stores.EMPTY)
    try:
        store.register({**{k: v for k, v in types.items() if k != HEADER}, HEADER: header})
        if not lazy:
            store.get_msgdef(name)  # generates the (de)serialisers now: an unusual definition fails here, once
    except Exception as err:
        raise TypeProblem(f"rosbags cannot build its type ({_first_line(err)})") from None
    return store


def ros1_store(types: Typesdict) -> Any:
    """A store for ROS1 definitions and md5sums: ``types`` with ROS1's Header, bounded strings and sequences
    unbounded (ROS1 has no bounds; their wire format is the unbounded one's)."""
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.EMPTY)
    unbounded = {k: (consts, [(f, _unbounded(d)) for f, d in fields]) for k, (consts, fields) in types.items()}
    try:
        store.register({**{k: v for k, v in unbounded.items() if k != HEADER}, HEADER: _header("ros1")})
    except Exception as err:
        raise TypeProblem(f"rosbags cannot build its ROS1 type ({_first_line(err)})") from None
    return store


def renamed(types: Typesdict, name: str, target: str) -> Typesdict:
    """``types`` with ``name``'s definition also under ``target`` (a renamed type keeps its fields)."""
    return types if target == name else {**types, target: types[name]}


@functools.lru_cache(maxsize=1)
def noetic_md5(name: str) -> str | None:
    """ROS1 Noetic's own md5sum of a type (None: Noetic has no such type)."""
    store = _store("ros1_noetic")
    return store.generate_msgdef(name)[1] if name in store.fielddefs else None


def _fallback_types(name: str, encoding: str) -> Typesdict:
    from rosbags.typesys import get_types_from_msg

    store = _store(FALLBACK[encoding])
    if name not in store.fielddefs:
        raise TypeProblem(f"the recording holds no definition of it, and rosbags' {FALLBACK[encoding]} has none")
    text = store.generate_msgdef(name, ros_version=1 if encoding == "ros1" else 2)[0]
    return get_types_from_msg(text, name)


@functools.lru_cache(maxsize=2)
def _store(which: str) -> Any:
    """One of rosbags' own stores (loaded once, only when needed: a store takes a tenth of a second)."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores(which))


@functools.lru_cache(maxsize=2)
def _header(encoding: str) -> Any:
    from rosbags.typesys import get_types_from_msg

    return get_types_from_msg(_HEADER_TEXT[encoding], HEADER)[HEADER]


def _modern_header(types: Typesdict) -> Typesdict:
    """``types`` with ``roslib/Header`` (the same fields and wire format) read as ``std_msgs/Header``."""
    if OLD_HEADER not in types:
        return types

    def modern(desc: Any) -> Any:
        kind, detail = desc
        if kind == _NAME and detail == OLD_HEADER:
            return (kind, HEADER)
        if kind in (_SEQUENCE, _ARRAY):
            return (kind, (modern(detail[0]), detail[1]))
        return desc

    out = {k: (consts, [(f, modern(d)) for f, d in fields]) for k, (consts, fields) in types.items() if k != OLD_HEADER}
    out.setdefault(HEADER, types[OLD_HEADER])
    return out


def _field_names(definition: Any) -> list[str]:
    return [field for field, _ in definition[1]]


def _unbounded(desc: Any) -> Any:
    kind, detail = desc
    if kind == _BASE and detail[0] == "string":
        return (kind, ("string", 0))
    if kind == _SEQUENCE:
        return (kind, (_unbounded(detail[0]), 0))
    if kind == _ARRAY:
        return (kind, (_unbounded(detail[0]), detail[1]))
    return desc


def _first_line(err: BaseException) -> str:
    text = str(err).strip().splitlines()
    return text[0].rstrip(":") if text else type(err).__name__
