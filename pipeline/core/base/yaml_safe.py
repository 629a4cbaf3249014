"""The one YAML loader of the project: bounded, unambiguous, finite.

Every YAML file the pipeline reads (campaign.yaml, params.yaml, boxes files, groups files,
stage templates, `key=value` overrides) goes through `load_yaml` / `loads_yaml`, which refuse
with the file, the key and the line:

- anchors and aliases (`&a` / `*a`): a 1 KB alias bomb expands to gigabytes in any loader
  that builds the document; no config of the project needs them;
- a key given twice in one mapping (PyYAML keeps the last one silently);
- a number that is not finite (`.nan`, `.inf`, `1e999`, or the strings `nan` / `inf` that
  pydantic would turn into floats);
- a file over `MAX_BYTES` or nested deeper than `MAX_DEPTH`;
- any tag outside the safe schema (`!!python/object` ...), as yaml.safe_load does.

The document is composed into nodes first (no aliases, so the node count is bounded by the
file's size), checked node by node with its key path, and only then constructed.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import yaml
from yaml.events import AliasEvent
from yaml.nodes import MappingNode, Node, ScalarNode, SequenceNode

MAX_BYTES = 64 << 20  # a boxes file of a long review is a few MB
MAX_DEPTH = 64


class YamlError(ValueError):
    """A YAML file that is not plain, finite data (the message names the file and key)."""


class _Loader(yaml.SafeLoader):
    """SafeLoader that refuses anchors and aliases while composing."""

    def compose_node(self, parent, index):  # noqa: D401 - PyYAML's hook
        event = self.peek_event()
        if isinstance(event, AliasEvent) or getattr(event, "anchor", None) is not None:
            mark = event.start_mark
            raise YamlError(
                f"line {mark.line + 1}: YAML anchors and aliases (&{event.anchor} / "
                f"*{event.anchor}) are not allowed: write the value out"
            )
        return super().compose_node(parent, index)


def _where(key_path: list[str]) -> str:
    return "`" + ".".join(key_path) + "`" if key_path else "the top level"


def _check(node: Node, key_path: list[str], depth: int) -> None:
    if depth > MAX_DEPTH:
        raise YamlError(f"{_where(key_path)}: nested deeper than {MAX_DEPTH} levels")
    line = node.start_mark.line + 1
    if isinstance(node, ScalarNode):
        value = node.value
        nonfinite = False
        if node.tag == "tag:yaml.org,2002:float":
            try:
                nonfinite = not math.isfinite(float(value.replace("_", "")))
            except ValueError:
                nonfinite = value.lower().lstrip("+-") in (".nan", ".inf")
        elif node.tag == "tag:yaml.org,2002:str" and len(value) < 64:
            try:  # pydantic reads the strings "nan", "inf", "1e999" as floats
                nonfinite = not math.isfinite(float(value))
            except ValueError:
                pass
        if nonfinite:
            raise YamlError(
                f"{_where(key_path)} (line {line}): {value!r} is not a finite number; "
                "give a finite value"
            )
    elif isinstance(node, SequenceNode):
        for i, item in enumerate(node.value):
            _check(item, [*key_path, str(i)], depth + 1)
    elif isinstance(node, MappingNode):
        seen: dict[str, int] = {}
        for k, v in node.value:
            key = k.value if isinstance(k, ScalarNode) else f"<{k.tag}>"
            if isinstance(k, ScalarNode) and k.value == "<<":
                raise YamlError(f"{_where(key_path)} (line {line}): merge keys `<<` not allowed")
            if key in seen:
                raise YamlError(
                    f"{_where([*key_path, key])}: given twice (lines {seen[key]} and "
                    f"{k.start_mark.line + 1}); keep one"
                )
            seen[key] = k.start_mark.line + 1
            _check(k, [*key_path, key], depth + 1)
            _check(v, [*key_path, key], depth + 1)


def loads_yaml(text: str | bytes, source: str = "<yaml>") -> Any:
    """Parse YAML text (see the module doc); errors start with `source: `."""
    if len(text) > MAX_BYTES:
        raise YamlError(f"{source}: {len(text)} bytes, over the limit of {MAX_BYTES} for YAML")
    try:
        loader = _Loader(text)
        try:
            node = loader.get_single_node()
            if node is None:
                return None
            _check(node, [], 0)
            return loader.construct_document(node)
        finally:
            loader.dispose()
    except YamlError as exc:
        raise YamlError(f"{source}: {exc}") from None
    except RecursionError:
        raise YamlError(f"{source}: nested too deeply to read") from None
    except yaml.YAMLError as exc:
        raise YamlError(f"{source}: not valid YAML: {' '.join(str(exc).split())}") from None
    except UnicodeDecodeError as exc:
        raise YamlError(f"{source}: not UTF-8 text: {exc}") from None


def load_yaml(path: str | Path) -> Any:
    """Read and parse a YAML file (see the module doc); errors name the file."""
    path = Path(path)
    size = path.stat().st_size
    if size > MAX_BYTES:
        raise YamlError(f"{path}: {size} bytes, over the limit of {MAX_BYTES} for YAML")
    return loads_yaml(path.read_bytes(), str(path))


def loads_json(text: str | bytes, source: str = "<json>") -> Any:
    """JSON with the same rules as `loads_yaml`: no duplicate keys, no NaN / Infinity."""
    import json

    def pairs(items: list[tuple[str, Any]]) -> dict:
        out: dict = {}
        for k, v in items:
            if k in out:
                raise YamlError(f"{source}: key {k!r} given twice; keep one")
            out[k] = v
        return out

    def constant(name: str) -> Any:
        raise YamlError(f"{source}: {name} is not a finite number")

    try:
        return json.loads(text, object_pairs_hook=pairs, parse_constant=constant)
    except YamlError:
        raise
    except RecursionError:
        raise YamlError(f"{source}: nested too deeply to read") from None
    except ValueError as exc:  # JSONDecodeError, UnicodeDecodeError
        raise YamlError(f"{source}: not valid JSON ({exc})") from None


__all__ = ["MAX_BYTES", "MAX_DEPTH", "YamlError", "load_yaml", "loads_json", "loads_yaml"]
