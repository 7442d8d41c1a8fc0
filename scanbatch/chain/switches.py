"""When a filter of a chain runs: its time windows (``active``) and its condition on a topic (``when``).

A chain file's filter may carry, beside name, type and params (in ROS 2 under ``filterN``)::

    active:                                   # windows on the recording's log-time axis, each [from, to)
      - {from: 12.5, to: 40.0}                # seconds after the recording's first message
      - {from_time: 1700000012.5}             # absolute (epoch seconds); a missing end: until the end
      - "60:75"                               # the --active form FROM:TO, seconds after the first message
    when: {topic: /docking/active, equals: true}   # the latest message on that topic at or before the scan

Both may be given (both must hold). ``when`` reads the ``data`` field of a std_msgs Bool, String, Int*,
UInt* or Float* topic, or ``field: a.b`` of any message type the recording defines, and tests it with one of
``equals: V``, ``in: [V, ...]``, or ``above: X`` and/or ``below: X`` (strictly; numbers only). These keys are
scanbatch's: ROS ignores them, and they are read here (never by the filters). Evaluating them over a
recording is scanbatch.chain.activity's job.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Collection, Mapping, Sequence
from dataclasses import dataclass, field
from decimal import Decimal, InvalidOperation
from typing import Any

from scanbatch.errors import ScanbatchError
from scanbatch.filters.notes import warn
from scanbatch.filters.spec import FilterSpec, line_of
from scanbatch.flavour import ROS2, Flavour
from scanbatch.scan import NS

SWITCH_KEYS = ("active", "when")  # the filter entry keys read here
END_OF_TIME = (1 << 63) - 1  # an open window's end (ns)
_TESTS = ("equals", "in", "above", "below")
_WHEN_KEYS = ("topic", "field", *_TESTS)
#: The std_msgs types whose ``data`` a ``when`` without ``field`` reads.
DATA_TYPES = frozenset(
    f"std_msgs/{kind}"
    for kind in (
        "Bool",
        "String",
        *(f"{sign}Int{bits}" for sign in ("", "U") for bits in (8, 16, 32, 64)),
        "Float32",
        "Float64",
    )
)


@dataclass(frozen=True)
class Bound:
    """One end of a window: ``ns`` after the recording's first message, or since the epoch (``absolute``)."""

    ns: int
    absolute: bool = False

    def resolve(self, origin_ns: int) -> int:
        return self.ns if self.absolute else origin_ns + self.ns

    def text(self) -> str:
        seconds = _seconds_text(self.ns)
        return f"epoch {seconds}" if self.absolute else f"{seconds} s"


@dataclass(frozen=True)
class Window:
    """[start, end) on the log-time axis; ``end`` None: until the end of the recording."""

    start: Bound
    end: Bound | None = None

    def span(self, origin_ns: int) -> tuple[int, int]:
        """The window in log-time nanoseconds, [lo, hi)."""
        return self.start.resolve(origin_ns), END_OF_TIME if self.end is None else self.end.resolve(origin_ns)

    def text(self) -> str:
        return f"[{self.start.text()}, {'end' if self.end is None else self.end.text()})"


@dataclass(frozen=True)
class Test:
    """What a condition's field must be: ``equals`` one value, be ``in`` several, or lie ``above``/``below``."""

    kind: str  # equals, in, range
    values: tuple[Any, ...] = ()  # equals: one; in: several
    above: float | None = None
    below: float | None = None

    def text(self) -> str:
        if self.kind == "equals":
            return f"== {_value_text(self.values[0])}"
        if self.kind == "in":
            return f"in [{', '.join(map(_value_text, self.values))}]"
        parts = []
        if self.above is not None:
            parts.append(f"> {self.above:g}")
        if self.below is not None:
            parts.append(f"< {self.below:g}")
        return " and ".join(parts)


@dataclass(frozen=True)
class Condition:
    """``when``: the test on a field of the latest message on ``topic`` at or before the scan (false before the
    first message). ``path`` names the field in the message (``('data',)``); ``field_given`` says whether the
    chain named it (else ``data`` of a std_msgs type is read)."""

    topic: str
    path: tuple[str, ...]
    test: Test
    field_given: bool = False
    where: str = field(default="", compare=False)

    def text(self) -> str:
        return f"{self.topic}: {'.'.join(self.path)} {self.test.text()}"


@dataclass(frozen=True)
class Switch:
    """When one filter runs: inside any of its ``windows`` (None: at any time) and while ``condition`` holds."""

    windows: tuple[Window, ...] | None = None
    condition: Condition | None = None
    where: str = field(default="", compare=False)
    overridden: bool = field(default=False, compare=False)  # the windows come from --active

    def text(self) -> str:
        """How ``scanbatch check`` shows it."""
        parts = []
        if self.windows is not None:
            by = " (--active)" if self.overridden else ""
            parts.append(f"active {', '.join(w.text() for w in self.windows)}{by}")
        if self.condition is not None:
            parts.append(f"when {self.condition.text()}")
        return "; ".join(parts)


def parse_switch(spec: FilterSpec, layout: Flavour) -> Switch | None:
    """The ``active`` and ``when`` of a filter entry (None when it has neither), errors with file:line.

    ``layout`` is the file's layout: a ROS 2 parameter file holding a list of mappings cannot be loaded by rcl
    (its lists hold scalars only), which gets a warning; the string form ``"FROM:TO"`` loads there.
    """
    if not spec.extra:
        return None
    windows = None
    if "active" in spec.extra:
        windows = _windows(spec.extra["active"], spec, layout)
    condition = _condition(spec.extra["when"], spec) if "when" in spec.extra else None
    return Switch(windows, condition, spec.where())


def _where(spec: FilterSpec, key: str, value: Any = None) -> str:
    line = getattr(value, "line", 0) or spec.extra_lines.get(key, spec.line)
    return f"{spec.source}:{line}: filter {spec.name!r}: {key}"


def _windows(value: Any, spec: FilterSpec, layout: Flavour) -> tuple[Window, ...]:
    where = _where(spec, "active", value)
    items = value if isinstance(value, list) else [value]
    if not items:
        raise ScanbatchError(f"{where}: an empty list leaves the filter off throughout (write enabled: false)")
    windows = []
    for item in items:
        if isinstance(item, str):
            windows.append(window_from_text(item, f"{where}: {item!r}"))
        elif isinstance(item, dict):
            windows.append(_window_mapping(item, _where(spec, "active", item)))
        else:
            raise ScanbatchError(
                f"{where}: each window is a mapping {{from: S, to: S}} (or from_time/to_time) or a string "
                f"'FROM:TO', not {item!r}"
            )
    if layout == ROS2 and isinstance(value, list) and any(isinstance(item, dict) for item in items):
        warn(
            f"{where}: a list of mappings cannot be loaded by rcl on a robot (ROS 2 parameter lists hold scalars "
            "only); write the windows as strings, e.g. ['12.5:40.0']"
        )
    return tuple(windows)


def _window_mapping(item: Mapping[str, Any], where: str) -> Window:
    for key in item:
        if key not in ("from", "to", "from_time", "to_time"):
            close = difflib.get_close_matches(str(key), ["from", "to", "from_time", "to_time"], n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise ScanbatchError(f"{where}: unexpected key {key!r} in a window{hint} (from, to, from_time, to_time)")
    bounds: list[Bound | None] = []
    for relative, absolute in (("from", "from_time"), ("to", "to_time")):
        if relative in item and absolute in item:
            raise ScanbatchError(f"{where}: give {relative} or {absolute}, not both")
        if relative in item:
            bounds.append(Bound(_seconds_ns(item[relative], f"{where}: {relative}", minimum=0)))
        elif absolute in item:
            bounds.append(Bound(_seconds_ns(item[absolute], f"{where}: {absolute}", minimum=0), absolute=True))
        else:
            bounds.append(None)
    start, end = bounds
    return _checked(Window(start or Bound(0), end), where)


def window_from_text(text: str, where: str) -> Window:
    """A window written ``FROM:TO`` in seconds after the recording's first message (``FROM:`` until the end,
    ``:TO`` from the start), as ``--active NAME=FROM:TO`` and a chain's string windows write it."""
    start, sep, end = text.partition(":")
    if not sep:
        raise ScanbatchError(f"{where}: write FROM:TO, seconds after the first message (12.5:40; 60: to the end)")
    lo = Bound(_seconds_ns(_number(start, where), f"{where}: FROM", minimum=0) if start.strip() else 0)
    hi = Bound(_seconds_ns(_number(end, where), f"{where}: TO", minimum=0)) if end.strip() else None
    return _checked(Window(lo, hi), where)


def _number(text: str, where: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise ScanbatchError(f"{where}: {text.strip()!r} is not a number of seconds") from None


def _checked(window: Window, where: str) -> Window:
    end = window.end
    if end is not None and end.absolute == window.start.absolute and end.ns <= window.start.ns:
        raise ScanbatchError(f"{where}: the window ends before it begins ({window.text()}); windows are [from, to)")
    return window


def _seconds_ns(value: Any, where: str, minimum: float) -> int:
    """A number of seconds as nanoseconds, exactly as written (decimal, not binary, rounding)."""
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ScanbatchError(f"{where} must be a finite number of seconds, not {value!r}")
    if value < minimum:
        raise ScanbatchError(f"{where} must be at least {minimum}, not {value!r}")
    try:
        return int((Decimal(repr(value)) * NS).to_integral_value())
    except InvalidOperation:  # pragma: no cover - finite numbers always convert
        raise ScanbatchError(f"{where}: {value!r} is not a number of seconds") from None


def _condition(value: Any, spec: FilterSpec) -> Condition:
    where = _where(spec, "when", value)
    if not isinstance(value, dict):
        raise ScanbatchError(f"{where}: write a mapping, e.g. {{topic: /docking/active, equals: true}}")
    for key in value:
        if key not in _WHEN_KEYS:
            close = difflib.get_close_matches(str(key), _WHEN_KEYS, n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise ScanbatchError(
                f"{spec.source}:{line_of(value, key)}: when: unexpected key {key!r}{hint} "
                f"(it takes {', '.join(_WHEN_KEYS)})"
            )
    topic = value.get("topic")
    if not isinstance(topic, str) or not topic:
        raise ScanbatchError(f"{where}: needs topic: the topic whose messages decide (e.g. /docking/active)")
    path = value.get("field", "data")
    if not isinstance(path, str) or not all(part.isidentifier() for part in path.split(".")):
        raise ScanbatchError(f"{where}: field must name a field of the message, e.g. data or mode.name, not {path!r}")
    return Condition(topic, tuple(path.split(".")), _test(value, where), "field" in value, where)


def _test(value: Mapping[str, Any], where: str) -> Test:
    given = [key for key in _TESTS if key in value]
    if not given:
        raise ScanbatchError(f"{where}: give a test: equals: V, in: [V, ...], above: X and/or below: X")
    if len(given) > 1 and set(given) != {"above", "below"}:
        raise ScanbatchError(f"{where}: give one test ({' or '.join(given)}); only above and below go together")
    if "equals" in value:
        return Test("equals", (_scalar(value["equals"], f"{where}: equals"),))
    if "in" in value:
        choices = value["in"]
        if not isinstance(choices, list) or not choices:
            raise ScanbatchError(f"{where}: in takes a list of values, e.g. in: [docking, charging]")
        return Test("in", tuple(_scalar(v, f"{where}: in") for v in choices))
    above, below = (_threshold(value.get(key), f"{where}: {key}") for key in ("above", "below"))
    if above is not None and below is not None and not above < below:
        raise ScanbatchError(f"{where}: above {above:g} and below {below:g} leave no value between them")
    return Test("range", above=above, below=below)


def _scalar(value: Any, where: str) -> Any:
    if not isinstance(value, bool | int | float | str):
        raise ScanbatchError(f"{where} takes a bool, a number or a string, not {value!r}")
    return value


def _threshold(value: Any, where: str) -> float | None:
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, int | float) or math.isnan(value):
        raise ScanbatchError(f"{where} takes a number, not {value!r}")
    return float(value)


# -- --active NAME=FROM:TO ----------------------------------------------------------------------------------


def split_active_options(values: Collection[str]) -> dict[str, list[str]]:
    """``--active NAME=FROM:TO`` (repeatable: several windows for one NAME) -> the ``FROM:TO`` texts per name."""
    spans: dict[str, list[str]] = {}
    for value in values:
        name, sep, span = value.rpartition("=")
        if not sep or not name:
            raise ScanbatchError(f"--active {value!r}: write NAME=FROM:TO, e.g. dock_box=12.5:40 (seconds)")
        spans.setdefault(name, []).append(span)
    return spans


def active_windows(active: Mapping[str, str | Sequence[str]]) -> dict[str, tuple[Window, ...]]:
    """Filter name -> its windows, each written ``FROM:TO`` (seconds after the first message; one text or several),
    as ``--active`` and ``filter_recording(active=...)`` give them."""
    windows = {}
    for name, given in active.items():
        spans = [given] if isinstance(given, str) else list(given)
        windows[name] = tuple(window_from_text(span, f"--active {name}={span}") for span in spans)
    return windows


def parse_active_options(values: Collection[str]) -> dict[str, tuple[Window, ...]]:
    """``--active NAME=FROM:TO`` (repeatable: several windows for one NAME) -> the windows per filter name."""
    return active_windows(split_active_options(values))


def _seconds_text(ns: int) -> str:
    text = f"{Decimal(ns) / NS:f}"
    return text.rstrip("0").rstrip(".") if "." in text else text


def _value_text(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    return repr(value) if isinstance(value, str) else f"{value:g}" if isinstance(value, float) else str(value)
