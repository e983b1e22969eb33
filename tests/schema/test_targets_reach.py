"""Every leaf of the scenario schema is reachable by ``--set`` and by a sweep, and lands where
editing the file puts it (the leaves found by walking the schema: :mod:`schema_leaves`)."""

from __future__ import annotations

import pytest
from schema_leaves import check_leaf, leaves

LEAVES = leaves()


@pytest.mark.parametrize("label", sorted(LEAVES))
def test_every_leaf_is_set_by_set_and_sweep_as_by_editing_the_file(label):
    problem = check_leaf(label, LEAVES[label])
    assert not problem, problem
