"""The files of a run directory by name, and the step log's line format: one home for the live daemon's
step log (``planner.service.checkpoint.StepLog``, appended per step) and the run report
(``planner.report.run_report``, written whole offline), so both give the same ``steps.jsonl``."""

from __future__ import annotations

import json
from collections.abc import Mapping
from typing import Any

STEPS_FILE = "steps.jsonl"
SUMMARY_FILE = "summary.json"
CHECKPOINT_FILE = "checkpoint.json"
PLANNER_STATE_FILE = "planner_state.jsonl"  # every published planner state (docs/planner-state-format.md)


def step_line(record: Mapping[str, Any]) -> str:
    """One record of ``steps.jsonl``: a JSON object on one line (no newline)."""
    return json.dumps(dict(record))
