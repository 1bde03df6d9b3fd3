"""Typed, validated access to ROS 2 parameters held in a flat ``{dotted.name: value}`` dict.

Every node and every in-process tool reads its configuration through these helpers, so that a
malformed configuration fails at start-up with an error naming the offending key, whether the
values came from ``--ros-args --params-file`` (the node side turns its parameters into such a
dict) or from :func:`load_parameter_file` (co-simulation, tests, the report).
"""
from __future__ import annotations

import math
import re
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

__all__ = [
    "ParameterError",
    "ParameterSpec",
    "KeyRecorder",
    "note_known",
    "load_parameter_file",
    "load_parameter_files",
    "flatten",
    "get_float",
    "get_positive_float",
    "get_int",
    "get_bool",
    "get_str",
    "get_choice",
    "get_float_array",
    "get_float_per_item",
    "get_str_array",
    "subtree",
]

_MISSING = object()


class _RosParameterLoader(yaml.SafeLoader):
    """YAML as rcl's parameter parser reads it: plain y/n/yes/no/on/off/true/false are booleans
    (so ``[x, y, yaw]`` holds a boolean there too; quote such names: ``[x, "y", yaw]``), and
    aliases (``*name``) are refused, as rcl refuses them (a recursive alias would otherwise
    build a structure without end)."""

    def compose_node(self, parent: Any, index: Any) -> Any:
        if self.check_event(yaml.AliasEvent):
            event = self.peek_event()
            raise yaml.composer.ComposerError(
                None, None, f"YAML aliases (*{event.anchor}) are not supported in ROS 2 "
                "parameter files", event.start_mark)
        return super().compose_node(parent, index)


_ROS_BOOLEANS = {"y": True, "yes": True, "on": True, "true": True,
                 "n": False, "no": False, "off": False, "false": False}


def _construct_ros_bool(loader: yaml.SafeLoader, node: yaml.Node) -> bool:
    return _ROS_BOOLEANS[loader.construct_scalar(node).lower()]


_RosParameterLoader.yaml_implicit_resolvers = {
    first: [(tag, regexp) for tag, regexp in resolvers if tag != "tag:yaml.org,2002:bool"]
    for first, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items()}
_RosParameterLoader.add_implicit_resolver(
    "tag:yaml.org,2002:bool",
    re.compile(r"^(?:y|Y|yes|Yes|YES|n|N|no|No|NO|true|True|TRUE|false|False|FALSE"
               r"|on|On|ON|off|Off|OFF)$"),
    list("yYnNtTfFoO"))
_RosParameterLoader.add_constructor("tag:yaml.org,2002:bool", _construct_ros_bool)


class ParameterError(ValueError):
    """A configuration value is missing, of the wrong type or out of range.

    ``key`` is the full dotted parameter name, so the message can point at the YAML line.
    """

    def __init__(self, key: str, problem: str):
        super().__init__(f"parameter '{key}': {problem}")
        self.key = key
        self.problem = problem


def flatten(tree: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Flatten nested YAML mappings into ROS 2 dotted parameter names."""
    flat: dict[str, Any] = {}
    for name, value in tree.items():
        key = f"{prefix}{name}"
        if isinstance(value, Mapping):
            flat.update(flatten(value, key + "."))
        else:
            flat[key] = value
    return flat


#: The largest parameter file read, bytes: far above any real one (a few kB), so a wrong path
#: (a log, a bag, a device) fails at once instead of filling the memory.
MAX_PARAMETER_FILE_BYTES = 4 * 1024 * 1024


def _read_document(path: Path) -> Any:
    """The YAML document of ``path``; every way it can fail is a ParameterError naming it."""
    try:
        with open(path, "rb") as stream:
            data = stream.read(MAX_PARAMETER_FILE_BYTES + 1)
    except FileNotFoundError:
        raise ParameterError(str(path), "parameter file not found") from None
    except IsADirectoryError:
        raise ParameterError(str(path), "is a directory, not a parameter file") from None
    except OSError as error:
        raise ParameterError(str(path), f"cannot be read: {error.strerror or error}") from None
    if len(data) > MAX_PARAMETER_FILE_BYTES:
        raise ParameterError(str(path), f"is larger than {MAX_PARAMETER_FILE_BYTES} bytes: "
                                        "not a parameter file")
    if b"\0" in data:
        raise ParameterError(str(path), "is a binary file, not a YAML parameter file")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as error:
        raise ParameterError(str(path), f"is not UTF-8 text (byte {error.start}): "
                                        "not a YAML parameter file") from None
    try:
        return yaml.load(text, Loader=_RosParameterLoader)  # noqa: S506
    except yaml.YAMLError as error:
        mark = getattr(error, "problem_mark", None)
        problem = getattr(error, "problem", None)
        detail = (f"line {mark.line + 1}, column {mark.column + 1}: {problem}"
                  if mark is not None and problem else " ".join(str(error).split()))
        raise ParameterError(str(path), f"not valid YAML: {detail}") from None
    except RecursionError:
        raise ParameterError(str(path), "is nested too deeply to be a parameter file") from None


def load_parameter_file(path: str | Path, node_name: str | None = None) -> dict[str, Any]:
    """Read a ROS 2 parameter YAML file into a flat dict.

    Takes the ``/**`` section and, when ``node_name`` is given, that node's own section
    (which wins over ``/**``), exactly as ``--ros-args --params-file`` would.

    Whatever the file holds, a problem is a :class:`ParameterError` whose key names the file
    (and the section): a missing file, a directory, a binary or non-UTF-8 file, one larger than
    ``MAX_PARAMETER_FILE_BYTES``, invalid YAML, YAML aliases (``*name``, which rcl refuses
    too), a document or ``ros__parameters`` that is not a mapping, or arrays ROS 2 cannot hold.
    """
    path = Path(path)
    document = _read_document(path)
    if not isinstance(document, Mapping):
        raise ParameterError(str(path), "a parameter file must be a mapping of node names")
    sections = ["/**"]
    if node_name:
        sections += [node_name, "/" + node_name.lstrip("/")]
    flat: dict[str, Any] = {}
    found = False
    for section in sections:
        body = document.get(section)
        if body is None:
            continue
        if not isinstance(body, Mapping) or "ros__parameters" not in body:
            raise ParameterError(f"{path}:{section}", "section has no 'ros__parameters'")
        values = body["ros__parameters"]
        if values is not None and not isinstance(values, Mapping):
            raise ParameterError(f"{path}:{section}.ros__parameters",
                                 f"must be a mapping of parameter names, got "
                                 f"{type(values).__name__}")
        try:
            section_values = flatten(values or {})
        except RecursionError:
            raise ParameterError(f"{path}:{section}", "is nested too deeply") from None
        for key, value in section_values.items():
            try:
                _check_ros_parameter_type(key, value)
            except ParameterError as error:
                raise ParameterError(key, f"{error.problem} (in {path})") from None
        flat.update(section_values)
        found = True
    if not found:
        raise ParameterError(str(path), f"no section among {sections}")
    return flat


def _check_ros_parameter_type(key: str, value: Any) -> None:
    """Reject what ``--params-file`` would reject, so in-process runs fail like the nodes do:
    a ROS 2 array parameter holds one type only (``[4.07, 3.05, 0]`` must be ``0.0``)."""
    if isinstance(value, list) and value:
        kinds = {bool if isinstance(item, bool) else type(item) for item in value}
        if len(kinds) > 1:
            names = sorted(kind.__name__ for kind in kinds)
            hint = ('quote names such as "y", "n", "on": unquoted they are booleans to ROS 2'
                    if {bool, str} <= kinds else "write 0.0, not 0")
            raise ParameterError(key, f"array mixes {names}; ROS 2 arrays hold one type ({hint})")
        kind = kinds.pop()
        if kind not in (bool, int, float, str):
            raise ParameterError(key, f"arrays of {kind.__name__} are not ROS 2 parameters")


def load_parameter_files(paths: Sequence[str | Path],
                         node_name: str | None = None) -> dict[str, Any]:
    """Load several parameter files; later files override earlier ones, as on the command line."""
    merged: dict[str, Any] = {}
    for path in paths:
        merged.update(load_parameter_file(path, node_name))
    return merged


def subtree(params: Mapping[str, Any], prefix: str) -> dict[str, Any]:
    """The parameters below ``prefix.`` with the prefix kept (for passing a section on)."""
    dotted = prefix.rstrip(".") + "."
    return {key: value for key, value in params.items() if key.startswith(dotted)}


@dataclass(frozen=True)
class ParameterSpec:
    """What a typed getter knows of one key: the ROS 2 parameter it describes.

    ``kind`` is the getter's type (``double``, ``integer``, ``bool``, ``string``,
    ``double_array``, ``double_or_array``, ``string_array``); ``minimum``/``maximum`` the
    inclusive range it checks (None: open); ``default`` the value taken when the key is absent
    (None: required or no default); ``choices`` the strings it accepts."""

    kind: str
    minimum: float | None = None
    maximum: float | None = None
    default: Any = None
    choices: tuple[str, ...] = ()

    def describe(self) -> str:
        """One line for a parameter descriptor's description."""
        parts = [self.kind]
        if self.choices:
            parts.append("one of " + ", ".join(self.choices))
        if self.minimum is not None or self.maximum is not None:
            low = "-inf" if self.minimum is None else f"{self.minimum:g}"
            high = "inf" if self.maximum is None else f"{self.maximum:g}"
            parts.append(f"in [{low}, {high}]")
        if self.default is not None:
            parts.append(f"default {self.default!r}")
        return "; ".join(parts)


class KeyRecorder(Mapping[str, Any]):
    """A read-only view of a flat parameter dict that remembers what a loader asked of it.

    ``asked`` holds every key looked up or tested with ``in`` (present or not): the keys the
    loader knows. ``specs`` holds, for the keys read through the typed getters of this module,
    their :class:`ParameterSpec`. Iterating does not count as asking.
    (:mod:`reathm_common.known_keys` turns this into unknown-key errors.)"""

    def __init__(self, params: Mapping[str, Any]):
        self._params = params
        self.asked: set[str] = set()
        self.specs: dict[str, ParameterSpec] = {}

    def __getitem__(self, key: str) -> Any:
        self.asked.add(key)
        return self._params[key]

    def __contains__(self, key: object) -> bool:
        if isinstance(key, str):
            self.asked.add(key)
        return key in self._params

    def __iter__(self) -> Iterator[str]:
        return iter(self._params)

    def __len__(self) -> int:
        return len(self._params)


def note_known(params: Mapping[str, Any], keys: Sequence[str]) -> None:
    """Ask for ``keys`` without reading them: the optional keys of a feature that is disabled,
    kept in a file for when it is enabled, count as known to the unknown-key check
    (:mod:`reathm_common.known_keys`) although nothing reads them now."""
    for key in keys:
        _ = key in params


def _note(params: Mapping[str, Any], key: str, kind: str, default: Any, **details: Any) -> None:
    """Record the spec of ``key`` when ``params`` is a :class:`KeyRecorder`."""
    if isinstance(params, KeyRecorder):
        plain = default if isinstance(default, (bool, int, float, str)) else None
        params.specs[key] = ParameterSpec(kind, default=plain, **details)


def _lookup(params: Mapping[str, Any], key: str, default: Any) -> Any:
    if key in params:
        return params[key]
    if default is _MISSING:
        raise ParameterError(key, "missing")
    return default


def _as_float(key: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(key, f"expected a number, got {type(value).__name__} {value!r}")
    result = float(value)
    if not math.isfinite(result):
        raise ParameterError(key, f"must be finite, got {value!r}")
    return result


def _check_range(key: str, value: float, minimum: float | None,
                 maximum: float | None) -> None:
    """Raise :class:`ParameterError` for ``key`` unless ``minimum <= value <= maximum`` (a
    bound of ``None`` is open)."""
    if minimum is not None and value < minimum:
        raise ParameterError(key, f"must be >= {minimum}, got {value}")
    if maximum is not None and value > maximum:
        raise ParameterError(key, f"must be <= {maximum}, got {value}")


def get_float(params: Mapping[str, Any], key: str, default: Any = _MISSING, *,
              minimum: float | None = None, maximum: float | None = None) -> float:
    """A finite number, optionally within [minimum, maximum]."""
    _note(params, key, "double", default, minimum=minimum, maximum=maximum)
    value = _as_float(key, _lookup(params, key, default))
    _check_range(key, value, minimum, maximum)
    return value


def get_positive_float(params: Mapping[str, Any], key: str, default: Any = _MISSING) -> float:
    """A finite number > 0."""
    value = get_float(params, key, default)
    _note(params, key, "double", default, minimum=0.0)
    if value <= 0.0:
        raise ParameterError(key, f"must be > 0, got {value}")
    return value


def get_int(params: Mapping[str, Any], key: str, default: Any = _MISSING, *,
            minimum: int | None = None, maximum: int | None = None) -> int:
    """An integer, optionally within [minimum, maximum]."""
    _note(params, key, "integer", default, minimum=minimum, maximum=maximum)
    value = _lookup(params, key, default)
    if isinstance(value, bool) or not isinstance(value, int):
        raise ParameterError(key, f"expected an integer, got {type(value).__name__} {value!r}")
    _check_range(key, value, minimum, maximum)
    return value


def get_bool(params: Mapping[str, Any], key: str, default: Any = _MISSING) -> bool:
    """A boolean (YAML true/false)."""
    _note(params, key, "bool", default)
    value = _lookup(params, key, default)
    if not isinstance(value, bool):
        raise ParameterError(key, f"expected true or false, got {value!r}")
    return value


def get_str(params: Mapping[str, Any], key: str, default: Any = _MISSING) -> str:
    """A non-empty string."""
    _note(params, key, "string", default)
    value = _lookup(params, key, default)
    if not isinstance(value, str) or not value:
        raise ParameterError(key, f"expected a non-empty string, got {value!r}")
    return value


def get_choice(params: Mapping[str, Any], key: str, choices: Sequence[str],
               default: Any = _MISSING) -> str:
    """A string out of ``choices``."""
    value = get_str(params, key, default)
    _note(params, key, "string", default, choices=tuple(choices))
    if value not in choices:
        raise ParameterError(key, f"must be one of {list(choices)}, got {value!r}")
    return value


def get_float_array(params: Mapping[str, Any], key: str, default: Any = _MISSING, *,
                    length: int | None = None, min_length: int = 0) -> list[float]:
    """A list of finite numbers, optionally of an exact length."""
    _note(params, key, "double_array", default)
    value = _lookup(params, key, default)
    if isinstance(value, (str, bytes)) or not isinstance(value, Sequence):
        raise ParameterError(key, f"expected a list of numbers, got {value!r}")
    numbers = [_as_float(f"{key}[{index}]", item) for index, item in enumerate(value)]
    if length is not None and len(numbers) != length:
        raise ParameterError(key, f"expected {length} numbers, got {len(numbers)}")
    if len(numbers) < min_length:
        raise ParameterError(key, f"expected at least {min_length} numbers, got {len(numbers)}")
    return numbers


def get_float_per_item(params: Mapping[str, Any], key: str, count: int,
                       default: Any = _MISSING, *, positive: bool = False) -> list[float]:
    """``count`` finite numbers, given as one number for every item or as a list of ``count``
    (e.g. ``rig.force_min: 5.0`` or one bound per cable). ``default`` (used when the key is
    absent) is read the same way; ``positive`` requires every number > 0."""
    _note(params, key, "double_or_array", default, minimum=0.0 if positive else None)
    value = _lookup(params, key, default)
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        numbers = [_as_float(key, value)] * count
    elif isinstance(value, Sequence) and not isinstance(value, (str, bytes)):
        numbers = get_float_array({key: value}, key, length=count)
    else:
        raise ParameterError(key, f"expected a number or a list of {count} numbers, "
                                  f"got {value!r}")
    if positive and any(number <= 0.0 for number in numbers):
        raise ParameterError(key, f"must be > 0, got {numbers}")
    return numbers


def get_str_array(params: Mapping[str, Any], key: str, default: Any = _MISSING, *,
                  min_length: int = 0, unique: bool = True) -> list[str]:
    """A list of non-empty strings (unique unless told otherwise)."""
    _note(params, key, "string_array", default)
    value = _lookup(params, key, default)
    if isinstance(value, (str, bytes)) or not isinstance(value, Sequence):
        raise ParameterError(key, f"expected a list of strings, got {value!r}")
    for index, item in enumerate(value):
        if not isinstance(item, str) or not item:
            raise ParameterError(f"{key}[{index}]", f"expected a non-empty string, got {item!r}")
    if len(value) < min_length:
        raise ParameterError(key, f"expected at least {min_length} names, got {len(value)}")
    if unique and len(set(value)) != len(value):
        raise ParameterError(key, f"names must be unique, got {list(value)}")
    return list(value)
