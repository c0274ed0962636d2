"""The docs how-to "Add your own constraint" runs, and its kind does what it says."""

from __future__ import annotations

import runpy
from pathlib import Path

import matplotlib
import pytest

from gmpc.kinds import registry

HOWTO = (Path(__file__).resolve().parents[1] / "docs" / "examples" / "tutorials"
         / "plot_08_own_constraint.py")


@pytest.fixture
def howto(capsys):
    matplotlib.use("Agg")
    try:
        yield runpy.run_path(str(HOWTO), run_name="howto")
    finally:
        registry.CONSTRAINTS.pop("workspace", None)
        import matplotlib.pyplot as plt

        plt.close("all")


def test_the_how_to_s_kind_is_one_class_and_every_formulation_keeps_it(howto, capsys):
    out = capsys.readouterr().out
    for form, run in howto["runs"].items():
        s = run.summary()
        assert s["failures"] == 0, form
        # held on the plant's poses (the Lie NMPC's model is exact; GMPC's half-planes
        # are about the exact rollout of its guess)
        assert run.pose[:, 1].max() <= 1.2 + 1e-6, form
        assert s["constraint_violation_max"] <= 1e-6, form
        assert run.pose[:, 1].max() > 1.15, form  # the edge is active, not avoided
    assert "workspace" in out and "upper corner" in out
    assert "constraints.workspace.upper" in out  # the bad value's message
