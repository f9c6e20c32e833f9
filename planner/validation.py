"""Loading YAML into pydantic models with errors that name the field and the bad value."""

from __future__ import annotations

from pathlib import Path
from typing import TypeVar

import yaml
from pydantic import BaseModel, ValidationError

M = TypeVar("M", bound=BaseModel)


class ConfigError(ValueError):
    """A mission/world/CLI input that cannot be used; the message names the field and the value."""


def format_validation_error(err: ValidationError, source: str) -> str:
    """One line per problem: ``source: field.path = value: message`` (a whole-model check, whose input
    is the mapping itself, names its fields in the message: ``source: message``)."""
    lines = []
    for e in err.errors():
        loc = ".".join(str(p) for p in e["loc"])
        val = e.get("input")
        msg = str(e["msg"])
        if isinstance(val, dict) and e["type"] == "value_error":
            msg = msg.removeprefix("Value error, ")
            lines.append(f"{source}: {loc + ': ' if loc else ''}{msg}")
            continue
        shown = "{...}" if isinstance(val, dict) else repr(val)
        lines.append(f"{source}: {loc or '(top level)'} = {shown}: {msg}")
    return "\n".join(lines)


class DuplicateKeyError(yaml.constructor.ConstructorError):
    """A mapping with the same key twice (PyYAML would silently keep the last one)."""


class StrictLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` that refuses duplicate mapping keys, naming the key and both lines."""

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict[object, object]:
        if isinstance(node, yaml.MappingNode):
            self.flatten_mapping(node)
            seen: dict[object, int] = {}
            for key_node, _ in node.value:
                key = self.construct_object(key_node, deep=True)
                try:
                    first = seen.get(key)
                except TypeError:  # unhashable key: the base class reports it
                    continue
                line = key_node.start_mark.line + 1
                if first is not None:
                    raise DuplicateKeyError(
                        None, None, f"duplicate key {key!r} (line {line}, first on line {first})"
                    )
                seen[key] = line
        return super().construct_mapping(node, deep=deep)


def parse_yaml(text: str, source: str) -> object:
    """YAML text (duplicate keys refused) -> data; errors are ``ConfigError`` naming ``source``."""
    try:
        return yaml.load(text, Loader=StrictLoader)  # noqa: S506 - StrictLoader is a SafeLoader
    except DuplicateKeyError as exc:
        raise ConfigError(f"{source}: {exc.problem}") from None
    except yaml.YAMLError as exc:
        one_line = " ".join(str(exc).split())
        raise ConfigError(f"{source}: not valid YAML: {one_line}") from None


def load_yaml(path: Path | str) -> object:
    """Read a YAML file (duplicate keys refused); raises ``ConfigError`` naming the file."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"{p}: cannot read: {exc.strerror or exc}") from None
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{p}: not UTF-8 text (byte {exc.start}: {exc.reason})") from None
    return parse_yaml(text, str(p))


def load_mapping(path: Path | str, what: str = "file") -> dict[object, object]:
    """A YAML file that must hold a non-empty mapping (a mission, a world, a trajectory)."""
    data = load_yaml(path)
    if data is None:
        raise ConfigError(f"{path}: empty {what} (expected a YAML mapping of its fields)")
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: not a {what}: expected a YAML mapping, got {type(data).__name__}")
    return data


def validate_model(model: type[M], data: object, source: str) -> M:
    """``model.model_validate`` raising ``ConfigError`` with field-named lines."""
    if data is None:
        data = {}
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(format_validation_error(exc, source)) from None


def load_model(model: type[M], path: Path | str, what: str = "file") -> M:
    """A non-empty YAML mapping validated as ``model``."""
    return validate_model(model, load_mapping(path, what), str(path))
