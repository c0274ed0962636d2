"""The registry of declaration kinds (gmpc.kinds): strict keys, capabilities, listings."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from gmpc import Spec
from gmpc.cli import main
from gmpc.compile import ocp_of
from gmpc.errors import GMPCError, ValidationError
from gmpc.kinds import registry, values
from gmpc.kinds.describe import capabilities_list, reference_table
from gmpc.kinds.registry import Declaration, Key
from gmpc.ocp import PathConstraint

OB = {"kind": "obstacle", "centre": [0.6, 0.3], "radius": 0.04}
DOCS = Path(__file__).resolve().parents[1] / "docs" / "constraints.rst"


# ---------------------------------------------------------------------------- no coercion
@pytest.mark.parametrize("entry, field, words", [
    ({**OB, "centre": ["0.6", "0.3"]}, "constraints.obstacle.centre", "2 numbers"),
    ({**OB, "centre": 0.6}, "constraints.obstacle.centre", "2 numbers"),
    ({**OB, "centre": [True, 0.3]}, "constraints.obstacle.centre", "2 numbers"),
    ({**OB, "centre": [0.6, 0.3, 0.0]}, "constraints.obstacle.centre", "2 numbers"),
    ({**OB, "radius": True}, "constraints.obstacle.radius", "finite number > 0"),
    ({**OB, "radius": "0.04"}, "constraints.obstacle.radius", "not a string"),
    ({**OB, "margin": False}, "constraints.obstacle.margin", "finite number >= 0"),
    ({"kind": "rate_limit", "max_rate": "5"}, "constraints.rate_limit.max_rate", "2 numbers"),
    ({"kind": "rate_limit", "max_rate": ["5", "30"]}, "constraints.rate_limit.max_rate",
     "2 numbers"),
    ({"kind": "rate_limit", "max_rate": True}, "constraints.rate_limit.max_rate", "2 numbers"),
    ({"kind": "rate_cost", "weight": "1"}, "costs.input_rate.weight", "2 numbers"),  # moved
    ({"kind": "corridor", "half_width": "0.1"}, "constraints.corridor.half_width",
     "not a string"),
    ({"kind": "corridor", "half_width": 0.1, "soft": {"l1": "10"}}, "constraints[0].soft.l1",
     "not a string"),
    ({**OB, "velocity": [1e300, 0.0]}, "constraints.obstacle.velocity", "within ±1000"),
    ({**OB, "velocity": [np.inf, 0.0]}, "constraints.obstacle.velocity", "finite"),
    ({**OB, "centre": [1e300, 0.0]}, "constraints.obstacle.centre", "within ±1e+06"),
    ({**OB, "kind": "cbf", "gamma": "0.3"}, "constraints.cbf.gamma", "not a string"),
])
def test_values_are_checked_not_coerced(entry, field, words):
    with pytest.raises(ValidationError) as exc:
        Spec(constraints=(entry,))
    assert exc.value.field == field
    assert words in str(exc.value)


def test_direct_construction_is_checked_too():
    from gmpc.kinds import Obstacle

    with pytest.raises(ValidationError) as exc:
        Obstacle(centre=("0.6", "0.3"), radius=0.04)  # type: ignore[arg-type]
    assert exc.value.field == "constraints.obstacle.centre"
    assert Obstacle(centre=np.array([0.6, 0.3]), radius=0.04).centre == (0.6, 0.3)


def test_unknown_keys_name_the_valid_ones_and_the_nearest():
    with pytest.raises(ValidationError) as exc:
        Spec(constraints=({**OB, "raduis": 0.1},))
    assert exc.value.field == "constraints[0]"
    assert "valid: centre, radius, margin" in str(exc.value)
    assert "Did you mean 'radius'?" in str(exc.value)
    with pytest.raises(ValidationError) as exc:
        Spec(constraints=({"kind": 3},))
    assert exc.value.field == "constraints[0].kind"
    assert f"valid: {', '.join(sorted(registry.CONSTRAINTS))}" in str(exc.value)


# ---------------------------------------------------------------------------- capabilities
@pytest.mark.parametrize("form", ["nmpc_euler", "nmpc_lie"])
@pytest.mark.parametrize("key, value", [("detour", 0.2), ("normal", "reference")])
def test_an_nmpc_refuses_half_plane_options_naming_what_it_takes(form, key, value):
    for kind in ("obstacle", "cbf"):
        entry = {**OB, "kind": kind, key: value, **({"gamma": 0.3} if kind == "cbf" else {})}
        with pytest.raises(ValidationError) as exc:
            Spec(formulation=form, constraints=(entry,))
        msg = str(exc.value)
        assert exc.value.field == f"constraints[0].{key}"
        assert f"formulation {form!r} does not take {key!r}" in msg
        assert "keys it takes: centre, radius, margin, velocity" in msg
        assert "normal" not in msg.split("takes:")[-1]
    Spec(formulation="gmpc", constraints=({**OB, key: value},))  # GMPC takes it


def test_supported_kinds_derive_from_capabilities():
    import problems

    assert problems.get("gmpc").supported_kinds() == ("cbf", "corridor", "ellipse", "obstacle",
                                                      "polygon", "rate_limit")
    assert problems.get("gmpc").supported_kinds("cost") == ("input", "input_rate", "lateral",
                                                            "terminal", "tracking")
    assert set(problems.get("nmpc_euler").capabilities) == {"geometry"}
    assert "linearized" in problems.get("gmpc").capabilities


# ---------------------------------------------------------------------------- a new kind
@dataclass(frozen=True)
class SpeedFloor(Declaration):
    """A test kind: ``μ_k ≥ low`` (no geometry), one term."""

    low: float
    kind = "speed_floor_test"
    summary = "test: mu_k >= low"
    keys = (Key("low", values.number(low=-1.0), "lowest speed (m/s), >= -1"),)

    def terms(self, ctx):  # noqa: D102
        u = ctx.ocp.model.u
        return [PathConstraint("speed_floor", u[0] - self.low, lb=0.0, ub=np.inf,
                               stages=tuple(range(ctx.ocp.horizon)))]


@pytest.fixture
def speed_floor():
    registry.register(SpeedFloor)
    yield SpeedFloor
    registry.CONSTRAINTS.pop(SpeedFloor.kind)


def test_a_registered_kind_is_taken_everywhere_the_registry_is_read(speed_floor, capsys):
    spec = Spec(constraints=({"kind": "speed_floor_test", "low": 0.05},))
    assert Spec.from_toml(spec.to_toml()) == spec
    ocp = ocp_of(spec)
    assert "speed_floor" in ocp.term_names() and ocp.is_qp
    with pytest.raises(ValidationError) as exc:
        Spec(constraints=({"kind": "speed_floor_test", "low": "0"},))
    assert exc.value.field == "constraints.speed_floor_test.low"
    assert main(["list", "constraints"]) == 0
    out = capsys.readouterr().out
    assert "speed_floor_test" in out and "lowest speed" in out
    with pytest.raises(GMPCError, match="already registered"):
        registry.register(SpeedFloor)


def test_registering_a_kind_whose_keys_are_not_fields_is_an_error():
    @dataclass(frozen=True)
    class Broken(Declaration):
        a: float
        kind = "broken_test"
        keys = (Key("b", values.number(), "not a field"),)

    with pytest.raises(GMPCError, match="not fields"):
        registry.register(Broken)
    assert "broken_test" not in registry.CONSTRAINTS


# ---------------------------------------------------------------------------- listings, docs
def test_gmpc_list_constraints_lists_every_kind_with_its_keys(capsys):
    assert main(["list", "constraints"]) == 0
    out = capsys.readouterr().out
    for name, cls in registry.CONSTRAINTS.items():
        assert f"  {name} " in out
        for key in cls.keys:
            assert key.name in out
    assert "[only gmpc]" in out  # the half-plane options
    assert main(["list", "costs"]) == 0


def test_the_docs_reference_table_is_the_registry_s():
    text = DOCS.read_text(encoding="utf-8")
    for part in (reference_table("constraint"), reference_table("cost"), capabilities_list()):
        assert part in text, "re-render the tables: gmpc.kinds.describe"


def test_symbolic_terms_are_built_once_from_the_kind_classes():
    ocp = ocp_of(Spec(formulation="nmpc_lie", constraints=(OB,)))
    g = next(t for t in ocp.constraints if t.name == "obstacle_0")
    assert isinstance(g.expr, ca.SX)


# ---------------------------------------------------------------------------- costs
def _loop(spec, steps=150):
    from gmpc import MPC, KinematicPlant, closed_loop
    from gmpc.references import circle

    ref = circle(0.15, 0.2, 0.02, steps)
    return closed_loop(MPC(spec, ref), KinematicPlant("turtlebot3"), ref,
                       start=(-0.06, -0.06, 0.0))


def test_the_old_rate_cost_spelling_warns_and_builds_the_same_controller():
    with pytest.warns(DeprecationWarning, match="input_rate"):
        old = Spec(constraints=({"kind": "rate_cost", "weight": [2.0, 1.0]},))
    new = Spec(costs=({"kind": "input_rate", "weight": [2.0, 1.0]},))
    assert old == new and not old.constraints
    np.testing.assert_array_equal(_loop(old, 60).u, _loop(new, 60).u)
    assert "input_rate" in Spec.from_toml(new.to_toml()).to_toml()


def test_a_tracking_cost_adds_to_q_exactly():
    q, w = (20000.0, 20000.0, 2000.0), (5000.0, 1000.0, 100.0)
    qf = tuple(100.0 * x for x in q)  # the default Qf would follow Q
    a = _loop(Spec(Q=tuple(x + y for x, y in zip(q, w, strict=True)), Qf=qf))
    b = _loop(Spec(Q=q, Qf=qf, costs=({"kind": "tracking", "weight": list(w)},)))
    np.testing.assert_allclose(a.u, b.u, rtol=0, atol=1e-9)
    c = _loop(Spec(Q=q, Qf=qf))
    assert np.max(np.abs(c.u - b.u)) > 1e-4  # and it does something


@pytest.mark.parametrize("form", ["gmpc", "nmpc_lie"])
def test_a_lateral_cost_holds_the_robot_closer_to_the_path_sideways(form):
    from gmpc import metrics

    plain = Spec(formulation=form, Q=(200.0, 200.0, 20.0))
    lat = Spec(formulation=form, Q=(200.0, 200.0, 20.0),
               costs=({"kind": "lateral", "weight": 2e4},))
    assert ocp_of(lat).is_qp == (form == "gmpc")
    runs = [_loop(s) for s in (plain, lat)]
    e_y = [np.sqrt(np.mean(metrics.lateral_offset(r.pose, r.pose_ref) ** 2)) for r in runs]
    assert e_y[1] < 0.7 * e_y[0]


def test_costs_are_checked_like_constraints():
    with pytest.raises(ValidationError) as exc:
        Spec(costs=({"kind": "lateral", "weight": "1"},))
    assert exc.value.field == "costs.lateral.weight"
    with pytest.raises(ValidationError) as exc:
        Spec(costs=({"kind": "obstacle", "centre": [0, 0], "radius": 1},))
    assert exc.value.field == "costs[0].kind" and "input_rate" in str(exc.value)
    with pytest.raises(ValidationError) as exc:
        Spec(costs=({"kind": "tracking", "weight": [1.0, -1.0, 0.0]},))
    assert exc.value.field == "costs.tracking.weight"
