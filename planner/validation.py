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
    """One line per problem: ``source: field.path = value: message``."""
    lines = []
    for e in err.errors():
        loc = ".".join(str(p) for p in e["loc"]) or "(top level)"
        val = e.get("input")
        shown = "{...}" if isinstance(val, dict) else repr(val)
        lines.append(f"{source}: {loc} = {shown}: {e['msg']}")
    return "\n".join(lines)


def load_yaml(path: Path | str) -> object:
    p = Path(path)
    try:
        return yaml.safe_load(p.read_text())
    except OSError as exc:
        raise ConfigError(f"{p}: cannot read: {exc.strerror or exc}") from exc
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{p}: not UTF-8 text (byte {exc.start}: {exc.reason})") from None
    except yaml.YAMLError as exc:
        raise ConfigError(f"{p}: not valid YAML: {exc}") from exc


def validate_model(model: type[M], data: object, source: str) -> M:
    """``model.model_validate`` raising ``ConfigError`` with field-named lines."""
    if data is None:
        data = {}
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(format_validation_error(exc, source)) from None


def load_model(model: type[M], path: Path | str) -> M:
    return validate_model(model, load_yaml(path), str(path))
