"""The experiment commands' option parsing (the commands themselves are tested with their experiments)."""

from __future__ import annotations

import pytest
import typer

from backend.cli.experiments import parse_grids


def test_grids_are_numbers_per_method_and_an_empty_grid_leaves_a_method_out():
    assert parse_grids(["evoi=0.1,0.2", "random=0", "uncertainty="]) == {
        "evoi": (0.1, 0.2),
        "random": (0.0,),
        "uncertainty": (),
    }


@pytest.mark.parametrize("spec", ["evoi", "=0.1", "evoi=a", "evoi=0.1,,0.2"])
def test_malformed_grids_are_refused(spec):
    with pytest.raises(typer.BadParameter, match="expected"):
        parse_grids([spec])
