"""``radarnav missions``: what is shipped (bundled missions, worlds, trajectories, by name), the
reference of every mission and world field generated from the pydantic models (``--reference``: the text of
docs/mission-reference.md, checked by tests/radarnav/test_cli_missions.py), or the JSON schema.
"""

from __future__ import annotations

import argparse
import json
import types
import typing
from typing import Any

from pydantic import BaseModel
from pydantic.fields import FieldInfo

#: The reference's heading; the rest is generated (``mission_reference``).
REFERENCE_INTRO = """# Mission file reference

Generated from the pydantic models of `planner/mission.py` (and the models it nests) by
`radarnav missions --reference > docs/mission-reference.md`; `tests/radarnav/test_cli_missions.py`
fails when this file and the models differ. Every key is optional unless marked *required*; unknown
keys are errors; every number must be finite. A mission file is YAML; relative paths are resolved
against the mission file's directory and a name without a suffix (`world: paper-room`,
`trajectory: T1`) is a bundled file (`radarnav missions` lists them).
"""


def _doc(obj: object) -> str:
    """The first paragraph of a docstring on one line, in Markdown (RST ````x```` -> ```x```)."""
    first = (getattr(obj, "__doc__", None) or "").strip().split("\n\n")[0]
    return " ".join(first.split()).replace("``", "`")


def _type_text(annotation: Any) -> str:
    """A field's type as a mission author reads it (``hold | land | rtl``, ``[float, float]``)."""
    origin = typing.get_origin(annotation)
    args = typing.get_args(annotation)
    if origin is typing.Literal:
        return " \\| ".join(f"`{a}`" for a in args)
    if origin in (typing.Union, types.UnionType):
        parts = [_type_text(a) for a in args if a is not type(None)]
        return " \\| ".join(parts) + (" \\| null" if type(None) in args else "")
    if origin is tuple:
        return "[" + ", ".join(_type_text(a) for a in args) + "]"
    if origin is list:
        return f"list of {_type_text(args[0])}"
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return "mapping"
    return getattr(annotation, "__name__", str(annotation))


def _bounds_text(info: FieldInfo) -> str:
    symbols = {"gt": ">", "ge": "≥", "lt": "<", "le": "≤", "min_length": "length ≥", "pattern": "matches"}
    out = []
    for m in info.metadata:
        for attr, sym in symbols.items():
            v = getattr(m, attr, None)
            if v is not None:
                out.append(f"{sym} `{v}`" if attr == "pattern" else f"{sym} {v:g}" if isinstance(v, float)
                           else f"{sym} {v}")  # fmt: skip
    return ", ".join(out)


def _default_text(info: FieldInfo) -> str:
    if info.is_required():
        return "*required*"
    d = info.get_default(call_default_factory=True)
    if isinstance(d, BaseModel):
        return "(section)"
    if d is None:
        return "null"
    if isinstance(d, bool):
        return str(d).lower()
    if isinstance(d, tuple):
        return json.dumps(list(d))
    if isinstance(d, float):
        return f"{d:g}"
    return f"`{d}`" if isinstance(d, str) and d else json.dumps(d)


def _rows(
    model: type[BaseModel],
    prefix: str,
    sections: list[tuple[str, type[BaseModel]]],
    documented: dict[type[BaseModel], str],
) -> list[str]:
    rows = []
    for name, info in model.model_fields.items():
        key = f"{prefix}{name}"
        ann = info.annotation
        if isinstance(ann, type) and issubclass(ann, BaseModel):
            where = f"(the section `{documented[ann]}` above)" if ann in documented else "(below)"
            if ann not in documented:
                sections.append((key, ann))
            rows.append(f"| `{key}` | mapping | (section) | | {_doc(ann)} {where} |")
            continue
        desc = " ".join((info.description or "").split()).replace("|", "\\|").replace("``", "`")
        rows.append(
            f"| `{key}` | {_type_text(ann)} | {_default_text(info)} | {_bounds_text(info)} | {desc} |"
        )
    return rows


#: The world part's heading (``mission_reference``).
WORLD_INTRO = """# World file reference

A world is the ground truth a simulation flies in (`radarnav simulate`, `evaluate`, `replay`, `sim`,
`radar`, `map`), generated from `sim/world.py`; the planner never reads it. Its `area` and
`link_budget` are the mission's `area` and `detector.link` sections above.
"""


def _tables(
    queue: list[tuple[str, type[BaseModel]]], top: str, documented: dict[type[BaseModel], str]
) -> list[str]:
    """One table per section, breadth first; a section of a model in ``documented`` is not repeated."""
    out = []
    while queue:
        key, model = queue.pop(0)
        nested: list[tuple[str, type[BaseModel]]] = []
        rows = _rows(model, f"{key}." if key else "", nested, documented)
        out.append(f"## `{key}`\n" if key else f"## {top}\n")
        out.append(f"{_doc(model)}\n")
        out.append("| key | type | default | bounds | meaning |\n|---|---|---|---|---|")
        out.extend(rows)
        out.append("")
        documented[model] = key
        queue.extend(nested)
    return out


def mission_reference() -> str:
    """docs/mission-reference.md: one table per section of a mission, in the models' field order, then
    the world file's."""
    from planner.mission import Mission
    from sim.world import Box, Point, TargetDraw, World

    documented: dict[type[BaseModel], str] = {}
    out = [REFERENCE_INTRO, *_tables([("", Mission)], "top level", documented), WORLD_INTRO]
    world: list[tuple[str, type[BaseModel]]] = [
        ("", World),
        ("objects[]", Box),
        ("target", Point),
        ("target_draw", TargetDraw),
    ]
    out += _tables(world, "top level of a world", documented)
    return "\n".join(out).rstrip() + "\n"


def cmd_missions(args: argparse.Namespace) -> int:
    from planner.catalog import bundled_dir, description, names

    if args.reference:
        print(mission_reference(), end="")
        return 0
    if args.schema:
        from planner.mission import Mission

        print(json.dumps(Mission.model_json_schema(), indent=2))
        return 0
    for kind, title, usage in (
        ("mission", "missions", "radarnav simulate|replay|run|evaluate NAME"),
        ("world", "worlds", "--world NAME, or world: NAME in a mission"),
        ("trajectory", "trajectories", "--trajectory NAME, --policy fixed:NAME"),
    ):
        print(f"{title} ({usage}; files in {bundled_dir(kind)}):")  # type: ignore[arg-type]
        for name in names(kind):  # type: ignore[arg-type]
            text = description(kind, name)  # type: ignore[arg-type]
            print(f"  {name:<20} {text}".rstrip())
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "missions",
        help="list the bundled missions, worlds and trajectories (usable by name)",
        description="List what is shipped with radarnav: missions, worlds and trajectories, each usable "
        "by its name wherever a file is expected; or print the mission and world file reference or the "
        "JSON schema.",
    )
    g = p.add_mutually_exclusive_group()
    g.add_argument(
        "--reference",
        action="store_true",
        help="print the mission and world file reference (Markdown) and exit",
    )
    g.add_argument("--schema", action="store_true", help="print the mission JSON schema and exit")
    p.set_defaults(func=cmd_missions)
