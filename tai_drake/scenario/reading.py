"""Reading scenario and start-state files: the raw YAML walked against the schema first, so an error names
the exact field, then ``yaml_load_typed`` and the semantic checks."""

# No "from __future__ import annotations": Drake's yaml_load_typed needs real (not string) field types.

import dataclasses as dc
import math
import re
import types
import typing
from pathlib import Path

import yaml
from pydrake.common.yaml import yaml_load_typed
from pydrake.multibody.parsing import ModelDirective
from pydrake.multibody.plant import MultibodyPlantConfig

from tai_drake.scenario.error import ScenarioError
from tai_drake.scenario.schema import InitialStateSpec, Scenario, state_from_spec
from tai_drake.scenario.validation import validate_initial_state, validate_scenario
from tai_drake.state import State
from tai_drake.text_input import not_utf8


class _TolerantLoader(yaml.SafeLoader):
    """Reads Drake's YAML tags (``!Rpy``, ``!AngleAxis``, ...) as plain mappings for field checking, numbers
    as YAML 1.2 (and Drake) read them (``1e300`` is a number, not a string), and refuses a key given twice
    in one mapping (YAML would keep the last silently)."""

    def construct_mapping(self, node, deep=False):
        seen: dict = {}
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)
            if key in seen:
                raise yaml.constructor.ConstructorError(
                    None, None, f"duplicate key {key!r} (first on line {seen[key] + 1})", key_node.start_mark)
            seen[key] = key_node.start_mark.line
        return super().construct_mapping(node, deep=deep)


# YAML 1.1 (PyYAML) wants a dot in a float ("1.0e300"); YAML 1.2 and Drake's parser do not
_TolerantLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"))


def _tagged(loader, suffix, node):
    if isinstance(node, yaml.MappingNode):
        return loader.construct_mapping(node, deep=True)
    if isinstance(node, yaml.SequenceNode):
        return loader.construct_sequence(node, deep=True)
    return loader.construct_scalar(node)


_TolerantLoader.add_multi_constructor("!", _tagged)


def _type_name(tp) -> str:
    return getattr(tp, "__name__", str(tp))


_DIRECTIVE_NAMES = {"name", "file", "parent", "child", "model_namespace", "base_frame"}  # strings in directives


def _check_raw(raw, tp, path: str, file: str) -> None:
    """Walk raw YAML data against a schema type; raise ScenarioError naming the first offending field."""
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if origin in (typing.Union, types.UnionType):
        if raw is None and type(None) in args:
            return
        inner = [a for a in args if a is not type(None)]
        _check_raw(raw, inner[0], path, file)
        return
    if dc.is_dataclass(tp):
        if not isinstance(raw, dict):
            raise ScenarioError(file, path, f"expected a mapping for {_type_name(tp)}, got {raw!r}")
        hints = typing.get_type_hints(tp)
        fields = {f.name: f for f in dc.fields(tp) if not f.metadata.get("internal")}
        for key, value in raw.items():
            sub = f"{path}.{key}" if path else str(key)
            if key not in fields:
                raise ScenarioError(file, sub, f"unknown field (known: {', '.join(fields)})")
            _check_raw(value, hints[key], sub, file)
        return
    if tp is ModelDirective or tp is MultibodyPlantConfig:
        if not isinstance(raw, dict):
            raise ScenarioError(file, path, f"expected a mapping, got {raw!r}")
        if tp is ModelDirective:
            for key, value in raw.items():
                if not isinstance(value, dict):
                    raise ScenarioError(file, f"{path}.{key}", f"expected a mapping, got {value!r:.60}")
                for name, v in value.items():
                    if name in _DIRECTIVE_NAMES and not isinstance(v, str):
                        raise ScenarioError(file, f"{path}.{key}.{name}", f"expected a string, got {v!r:.60}")
        return  # Drake's own loader checks the rest and its message is precise enough below
    if origin is list:
        if not isinstance(raw, list):
            raise ScenarioError(file, path, f"expected a list, got {raw!r}")
        for i, item in enumerate(raw):
            _check_raw(item, args[0], f"{path}[{i}]", file)
        return
    if origin is dict:
        if not isinstance(raw, dict):
            raise ScenarioError(file, path, f"expected a mapping, got {raw!r}")
        for key, value in raw.items():
            _check_raw(value, args[1], f"{path}.{key}", file)
        return
    if tp is float:
        if isinstance(raw, bool) or not isinstance(raw, (int, float)):
            raise ScenarioError(file, path, f"expected a number, got {raw!r}")
        if not math.isfinite(raw) and not (raw == math.inf and path.endswith("max_distance")):
            raise ScenarioError(file, path, f"must be a finite number, got {raw!r}")
        return
    if tp is int:
        if isinstance(raw, bool) or not isinstance(raw, int):
            raise ScenarioError(file, path, f"expected an integer, got {raw!r}")
        return
    if tp is bool:
        if not isinstance(raw, bool):
            raise ScenarioError(file, path, f"expected true or false, got {raw!r}")
        return
    if tp is str:
        if not isinstance(raw, str):
            raise ScenarioError(file, path, f"expected a string, got {raw!r}")
        return


def _read_yaml(path: Path, what: str):
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ScenarioError(path, "", f"{what} file not found") from None
    except IsADirectoryError:
        raise ScenarioError(path, "", f"is a directory, not a {what} file") from None
    except UnicodeDecodeError as e:
        raise ScenarioError(path, "", f"{not_utf8(e)}; save the {what} file as UTF-8") from None
    except OSError as e:
        raise ScenarioError(path, "", f"cannot read {what} file ({e.strerror})") from None
    try:
        raw = yaml.load(text, Loader=_TolerantLoader)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f"line {mark.line + 1}" if mark else ""
        raise ScenarioError(path, where, f"not valid YAML ({getattr(e, 'problem', e)})") from None
    except RecursionError:
        raise ScenarioError(path, "", "not valid YAML (nested too deeply)") from None
    return text, raw


def load_scenario(path: str | Path) -> Scenario:
    """Load and validate a scenario file; raises ScenarioError with the file and field on bad input."""
    path = Path(path)
    text, raw = _read_yaml(path, "scenario")
    if not isinstance(raw, dict):
        raise ScenarioError(path, "", "expected a mapping of scenario sections at the top level")
    _check_raw(raw, Scenario, "", str(path))
    for section in ("objects", "initial_state", "sampling", "demonstrations", "success", "planner", "directives"):
        if section not in raw:
            raise ScenarioError(path, section, "required section is missing")
    try:
        scenario = yaml_load_typed(schema=Scenario, data=text)
    except (RuntimeError, ValueError, TypeError, AssertionError, KeyError) as e:
        raise ScenarioError(path, "", f"does not match the scenario schema ({type(e).__name__}: {e})") from None
    scenario.source = str(path)
    validate_scenario(scenario, raw)
    return scenario


def load_initial_state(path: str | Path, scenario: Scenario) -> State:
    """An ``--initial-state`` file: the same shape as a scenario's ``initial_state`` section.

    Objects it leaves out keep the scenario's pose; fixed objects cannot be moved by it.
    """
    path = Path(path)
    _, raw = _read_yaml(path, "initial-state")
    if isinstance(raw, dict) and "initial_state" in raw and len(raw) == 1:
        raw = raw["initial_state"]
        prefix = "initial_state"
    else:
        prefix = ""
    if not isinstance(raw, dict):
        raise ScenarioError(path, prefix, "expected a mapping with 'robot' and/or 'objects'")
    _check_raw(raw, InitialStateSpec, prefix, str(path))
    try:
        spec = yaml_load_typed(schema=InitialStateSpec, data=yaml.safe_dump(raw))
    except (RuntimeError, ValueError, TypeError, AssertionError, KeyError) as e:
        raise ScenarioError(path, prefix, f"does not match the initial-state schema ({type(e).__name__}: {e})"
                            ) from None
    merged = dc.replace(scenario.initial_state, objects=dict(scenario.initial_state.objects))
    if "robot" in raw:
        merged.robot = spec.robot
    names = scenario.object_names
    join = (lambda k: f"{prefix}.{k}") if prefix else (lambda k: k)
    for name, pose in spec.objects.items():
        if name not in names:
            raise ScenarioError(path, join(f"objects.{name}"), f"unknown object (objects: {', '.join(names)})")
        if scenario.object(name).fixed:
            raise ScenarioError(path, join(f"objects.{name}"), "is fixed furniture; it cannot be moved")
        merged.objects[name] = pose
    validate_initial_state(merged, names, prefix or "initial_state", str(path))
    return state_from_spec(merged, names)
