"""The table of `make mutation` (tests/mutation.py) names what exists: each module, each function
it mutates, each test it selects. A renamed test or function would otherwise leave a module with
no tests or no mutants, and its row in docs/testing.md would no longer measure anything."""

from __future__ import annotations

import ast

import pytest

from tests.mutation import MODULES, Module, doc_diff, doc_name, known_reasons, markdown
from tests.paths import REPO_ROOT


def _defined(path: str) -> set[str]:
    """``name`` of every top-level function and ``Class.method`` of every method in ``path``."""
    tree = ast.parse((REPO_ROOT / path).read_text(encoding="utf-8"))
    out: set[str] = set()
    for node in tree.body:
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            out.add(node.name)
        elif isinstance(node, ast.ClassDef):
            out |= {
                f"{node.name}.{n.name}"
                for n in node.body
                if isinstance(n, ast.FunctionDef | ast.AsyncFunctionDef)
            }
    return out


@pytest.mark.parametrize("module", MODULES, ids=lambda m: m.path)
def test_every_module_function_and_test_of_the_table_exists(module: Module) -> None:
    assert (REPO_ROOT / module.path).is_file(), module.path
    defined = _defined(module.path)
    for function in module.functions:
        assert function == "*" or function in defined, (module.path, function)
    assert module.tests, module.path
    for test in module.tests:
        file, _, name = test.partition("::")
        assert (REPO_ROOT / file).is_file(), test
        if name:
            assert name in _defined(file), test


def test_the_table_has_each_module_once() -> None:
    paths = [m.path for m in MODULES]
    assert len(paths) == len(set(paths)), paths


def test_survivors_are_named_and_carried_over_as_the_docs_list_them() -> None:
    assert (
        doc_name("planner.service.daemon.x\u01c1MissionDaemon\u01c1_fly__mutmut_8") == "MissionDaemon._fly #8"
    )
    assert doc_name("planner.protocol.scan.x_decode_scan__mutmut_10") == "decode_scan #10"
    assert doc_diff("-    a = b(1)\n+    a = b(2)") == "a = b(1) → a = b(2)"
    assert doc_diff("-  x\n-  y\n+  x and y") == "x → y → x and y"
    row = {
        "module": "planner/safety.py", "mutants": 3, "killed": 1, "timeout": 1, "survived": 1,
        "other": {}, "killed_pct": 66.7, "seconds": 1.0,
        "survivors": [{"mutant": "planner.safety.x_f__mutmut_3", "status": "survived", "diff": "-a\n+b"}],
    }  # fmt: skip
    fresh = markdown([row])
    assert "| `planner/safety.py` | 3 | 1 | 1 | 1 | - | 66.7 | 1.0 | - |" in fresh  # no CPU seconds
    with_cpu = markdown([{**row, "cpu_seconds": 2.5}])
    assert "| `planner/safety.py` | 3 | 1 | 1 | 1 | - | 66.7 | 1.0 | 2.5 |" in with_cpu
    assert "- `f #3`: `a → b` — **reason needed**" in fresh
    # a reason written in the docs is carried over to the next run's list, even when the number moved
    doc = "- `f #7`: `a → b` — equivalent: the same value.\n"
    row["survivors"][0]["mutant"] = "planner.safety.x_f__mutmut_9"  # type: ignore[index]
    assert "- `f #9`: `a → b` — equivalent: the same value." in markdown([row], known_reasons(doc))
