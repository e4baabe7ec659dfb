"""The ``sweep:`` block of a scenario file, validated on first use.

Scenario files are validated with a model whose ``sweep:`` field looks the
sweep's model (teamstack.sweep.spec) up when a file has such a block
(``schema.validated_by``); the JSON Schema is written from the form that holds
the sweep's model itself. Both forms come from one definition
(``models._document``): here they must accept the same blocks and refuse the
same ones with the same message, line and key.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from pydantic import ValidationError

from teamstack.errors import ScenarioError
from teamstack.scenario import models, parse_scenario, registry
from teamstack.scenario.validate import _schema_error
from teamstack.scenario.yamltree import compose, to_plain

SMALL = Path(__file__).parent / "data" / "sweeps" / "small.yaml"
BASE = SMALL.read_text(encoding="utf-8").split("\nsweep:")[0] + "\nsweep:\n"

BLOCKS = [
    "  runs: 3\n  parameters:\n    robots.R1.pose: {sampler: perturbb, std: [0.1, 0.1]}\n",
    "  runs: 3\n  parameters:\n    tasks.reach.gain.tf: {sampler: normal, mean: 2, sd: 1}\n",
    "  runs: 3\n  parameters:\n    tasks.reach.gain.tf: {sampler: uniform, low: 3, high: 1}\n",
    "  runs: 3\n  parameters:\n    tasks.reach.gain.tf: {sampler: uniform, low: 1}\n",
    "  runs: 3\n  parameters:\n    tasks.reach.gain.tf: {sampler: perturb, std: [0.1, x]}\n",
    "  parameters:\n    tasks.reach.gain.tf: {sampler: uniform, low: 1, high: 3}\n",
    "  runs: 3\n  rnus: 4\n",
    "  runs: 0\n",
    "  runs: 2\n  success: {min_clearance: -1, residual_ratio_maxx: 2}\n",
    "  runs: 2\n  parameters: [1, 2]\n",
    "  []\n",
    "  runs: 2\n  parameters:\n    tasks.reach.gain.tf: {sampler: grid, values: [1.5, 2.0]}\n",
]


def _outcome(lazy: bool, text: str):
    root = compose(text)
    assert root is not None
    model = models._document(registry.registry_version(), lazy)[0]
    try:
        doc = model.model_validate(to_plain(root))
    except ValidationError as exc:
        err = _schema_error(root, exc)
        return ("refused", err.message, err.line, err.key)
    return ("accepted", doc.sweep.model_dump() if doc.sweep is not None else None)


@pytest.mark.parametrize("block", BLOCKS)
def test_both_forms_of_the_document_agree(block: str) -> None:
    text = BASE + block
    assert _outcome(True, text) == _outcome(False, text)


def test_the_blocks_cover_both_outcomes() -> None:
    outcomes = [_outcome(True, BASE + b)[0] for b in BLOCKS]
    assert "accepted" in outcomes and outcomes.count("refused") >= 8


def test_a_bad_sweep_block_is_reported_at_its_line_and_key() -> None:
    text = BASE + BLOCKS[1]
    line = text.splitlines().index("    tasks.reach.gain.tf: {sampler: normal, mean: 2, sd: 1}") + 1
    with pytest.raises(ScenarioError) as info:
        parse_scenario(text, source="small.yaml")
    assert str(info.value).startswith(f"small.yaml:{line}: sweep.parameters.tasks.reach.gain.tf.sd: ")
    assert "unknown key 'sd' in a normal sampler; did you mean 'std'?" in str(info.value)


def test_a_valid_sweep_block_is_the_sweeps_model() -> None:
    from teamstack.sweep.spec import SweepSpec

    root = compose(SMALL.read_text(encoding="utf-8"))
    doc = models.document_model().model_validate(to_plain(root))
    assert isinstance(doc.sweep, SweepSpec) and doc.sweep.runs == 24 and doc.sweep.seed == 7
    assert set(doc.sweep.parameters) == {"robots.R1.pose", "obstacles.O1.position", "tasks.reach.gain.tf",
                                         "tasks.reach.gain.delta"}
