"""Fallbacks keep the hard input limits and stay out of keep-outs; contradictions refused.

The solver is made to fail on chosen steps (its status replaced by ``infeasible`` after the
real solve), so every fallback kind runs: ``reference`` (no plan yet), ``shifted`` (a plan
left) and ``brake`` (the others would enter a keep-out).
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Iterable

import numpy as np
import pytest

from analysis.tables import run_table
from gmpc import MPC, KinematicPlant, Spec, closed_loop
from gmpc.controllers.fallback import InputLimits
from gmpc.errors import CollisionWarning, StallWarning, ValidationError
from gmpc.record import RunRecord
from gmpc.references import circle, from_inputs
from gmpc.status import Status

DT = 0.02
RATE = (0.5, 1.0)  # m/s², rad/s²: 0.01 m/s and 0.02 rad/s per step
RATE_LIMIT = {"kind": "rate_limit", "max_rate": list(RATE)}
#: 4 s straight ahead at 0.2 m/s; a post on the path at x = 0.6 m
LINE = from_inputs(np.tile([0.2, 0.0], (200, 1)), DT, name="line")
POST = {"kind": "obstacle", "centre": [0.6, 0.0], "radius": 0.05, "margin": 0.02}


def failing(mpc: MPC, fail: Callable[[int], bool],
            after: Callable[[int, np.ndarray], None] | None = None) -> list[int]:
    """Make ``mpc``'s solves report ``infeasible`` at the steps ``fail(k)``.

    The real solve runs first (its statistics stay valid); ``after(k, plan)`` may change
    the plan a successful step leaves (a fault). Returns the list of steps solved.
    """
    step, solved = mpc.problem.step, []

    def wrapped(*args, **kwargs):
        status = step(*args, **kwargs)
        k = mpc._k
        solved.append(k)
        if fail(k):
            return Status.INFEASIBLE
        if after is not None and status.ok:
            after(k, mpc.problem.plan)
        return status

    mpc.problem.step = wrapped  # type: ignore[method-assign]
    return solved


def rates(rec, steps: Iterable[int] | np.ndarray) -> np.ndarray:
    """|Δu|/dt of the commands at ``steps`` relative to the input applied before (rest at 0)."""
    prev = np.vstack([np.zeros(2), rec.u])[:-1]
    k = np.asarray(list(steps) if not isinstance(steps, np.ndarray) else steps)
    return np.abs(rec.u_cmd[k] - prev[k]) / rec.dt


# ---------------------------------------------------------------------------- (a) limits
def test_the_reference_fallback_keeps_the_input_bounds_and_the_rate_limit():
    ref = circle(0.15, 0.2, DT, 60)
    spec = Spec(u_min=(-0.1, -0.1), u_max=(0.1, 0.1), constraints=(RATE_LIMIT,))
    mpc = MPC(spec, ref, allow_reference_outside_bounds=True)
    failing(mpc, lambda k: True)
    rec = closed_loop(mpc, KinematicPlant("turtlebot3"), ref, start=(0.0, 0.0, 0.0))
    assert set(rec.fallback) == {"reference"}
    # unprojected it would jump from rest to (0.15, 0.2): 7.5 m/s², 10 rad/s², over the box
    assert np.all(np.abs(ref.u_d[0]) / DT > RATE) and np.all(ref.u_d[0] > 0.1)
    assert np.max(np.abs(rec.u_cmd), axis=0) == pytest.approx([0.1, 0.1])
    assert np.all(rates(rec, range(rec.steps)) <= np.array(RATE) + 1e-9)
    # it ramps at the rate limit to the bound and stays there
    assert rec.u_cmd[:5, 0] == pytest.approx(0.01 * np.arange(1, 6))
    assert rec.u_cmd[:5, 1] == pytest.approx(0.02 * np.arange(1, 6))
    assert np.allclose(rec.u_cmd[10:], [0.1, 0.1])
    assert np.array_equal(rec.u, rec.u_cmd)  # nothing left for the plant to clip


@pytest.mark.parametrize("fault", [False, True], ids=["plan as solved", "corrupt plan"])
def test_the_shifted_fallback_keeps_the_bounds_and_the_rate_limit(fault):
    ref = circle(0.15, 0.2, DT, 40)
    spec = Spec(horizon=10, constraints=(RATE_LIMIT,))
    mpc = MPC(spec, ref)
    kept: dict[int, np.ndarray] = {}
    wild = np.tile([[0.4, -4.0], [-0.4, 4.0]], (5, 1))[1:]  # beyond the box and the rate

    def after(k: int, plan: np.ndarray) -> None:
        if k == 9:
            if fault:  # a plan that breaks the limits (an inaccurate solve, a bug)
                plan[1:] = wild
            kept[k] = np.array(plan)

    failing(mpc, lambda k: 10 <= k < 25, after)
    rec = closed_loop(mpc, KinematicPlant("turtlebot3"), ref, start=(0.0, 0.0, 0.0))
    shifted = np.arange(10, 19)  # the plan's 9 remaining inputs, then the reference
    assert list(rec.fallback[shifted]) == ["shifted"] * 9
    assert set(rec.fallback[19:25]) == {"reference"}
    failed = np.flatnonzero(rec.fallback != "")
    u_max = np.array([0.22, 2.84])  # the TurtleBot's box
    assert np.all(np.abs(rec.u_cmd[failed]) <= u_max + 1e-12)
    r = rates(rec, failed)
    assert np.all(r <= np.array(RATE) + 1e-9)
    if fault:
        # the corrupt plan asked for 40 m/s² and 400 rad/s²; applied: the rate limit
        assert np.abs(np.diff(kept[9], axis=0)).max(axis=0) / DT == pytest.approx([40, 400])
        assert np.max(r[:9], axis=0) == pytest.approx(RATE)
    else:  # a plan within the limits is applied as it was solved
        np.testing.assert_allclose(rec.u_cmd[shifted], kept[9][1:], atol=1e-8)


def test_braking_decelerates_at_the_rate_limit_and_stays_out_of_the_keep_out():
    spec = Spec(horizon=30, constraints=(RATE_LIMIT, POST))
    mpc = MPC(spec, LINE)
    failing(mpc, lambda k: True)
    plant = KinematicPlant("turtlebot3", obstacles=spec.constraints)
    with pytest.warns(StallWarning) as caught:  # it waits in front of the post
        rec = closed_loop(mpc, plant, LINE, start=(0.0, 0.0, 0.0))
    assert not [w for w in caught if issubclass(w.category, CollisionWarning)]
    s = rec.summary()
    assert s["stall_steps"] > 0
    assert "brake" in s["fallbacks"] and "reference" in s["fallbacks"]
    assert s["collision_steps"] == 0
    # the unicycle rollout is the plant's motion: not even the margin is entered
    assert s["clearance_min"] >= POST["margin"] - 1e-9
    assert rec.pose[:, 0].max() < 0.6 - 0.07  # stopped in front of it
    assert np.all(rates(rec, range(rec.steps)) <= np.array(RATE) + 1e-9)
    assert np.all(np.abs(rec.u_cmd) <= np.array([0.22, 2.84]) + 1e-12)
    kb = int(np.argmax(rec.fallback == "brake"))
    assert rec.u[kb - 1, 0] == pytest.approx(0.2)  # it had reached cruise speed
    stop = kb + np.arange(20)  # 0.2 m/s to rest at 0.5 m/s²: 20 steps of 0.01 m/s
    assert rec.u_cmd[stop, 0] == pytest.approx(0.2 - 0.01 * np.arange(1, 21), abs=1e-12)


def test_a_brake_aims_for_the_bound_nearest_rest():
    lim = InputLimits.of((0.05, -1.0), (0.2, 1.0), (), DT)  # no rate limit: at once
    assert lim.brake(np.array([0.2, 0.5]), 3) == pytest.approx(np.tile([0.05, 0.0], (3, 1)))
    lim = InputLimits.of((-0.2, -1.0), (0.2, 1.0), Spec(constraints=(RATE_LIMIT,)).constraints,
                         DT)
    prof = lim.brake(np.array([0.025, -0.05]), 4)
    np.testing.assert_allclose(prof, [[0.015, -0.03], [0.005, -0.01], [0, 0], [0, 0]],
                               atol=1e-15)
    seq = lim.project(np.array([[0.3, 2.0], [-0.3, -2.0]]), np.array([0.0, 0.0]))
    np.testing.assert_allclose(seq, [[0.01, 0.02], [0.0, 0.0]], atol=1e-15)


# ---------------------------------------------------------------------------- (b), (c)
def test_a_fallback_unaware_of_the_post_drives_into_it_and_the_run_says_so():
    # the same failing solver without the obstacle in its spec: the reference fallback is
    # not checked and runs through the post; the plant measures it
    spec = Spec(horizon=30, constraints=(RATE_LIMIT,))
    mpc = MPC(spec, LINE)
    failing(mpc, lambda k: True)
    plant = KinematicPlant("turtlebot3", obstacles=Spec(constraints=(POST,)).constraints)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        rec = closed_loop(mpc, plant, LINE, start=(0.0, 0.0, 0.0))
    hits = [w for w in caught if issubclass(w.category, CollisionWarning)]
    s = rec.summary()
    n = s["collision_steps"]
    assert n == 25  # a 0.1 m chord at 0.2 m/s (4 mm per step)
    inside = np.flatnonzero(rec.to_frame()["clearance"].to_numpy() < 0)
    assert len(hits) == 1
    msg = str(hits[0].message)
    assert "\n" not in msg and f"on {n} of 200 steps" in msg
    assert f"first at t = {rec.t[inside[0]]:.2f} s" in msg and "collision_steps" in msg
    table = run_table(rec)
    assert table["collision_steps"].iloc[0] == n
    assert s["clearance_min"] < 0


def test_a_run_without_collisions_does_not_warn():
    spec = Spec(horizon=20, constraints=(RATE_LIMIT,))
    ref = from_inputs(np.tile([0.1, 0.0], (50, 1)), DT)
    plant = KinematicPlant("turtlebot3", obstacles=Spec(constraints=(POST,)).constraints)
    with warnings.catch_warnings():
        warnings.simplefilter("error", CollisionWarning)
        rec = closed_loop(MPC(spec, ref), plant, ref, start=(0.0, 0.0, 0.0))
    assert rec.summary()["collision_steps"] == 0


# ---------------------------------------------------------------------------- (d) build time
def test_input_bounds_with_lower_above_upper_are_refused():
    with pytest.raises(ValidationError, match=r"u_min \[0.1, -1.0\] exceeds u_max") as exc:
        Spec(u_min=(0.1, -1.0), u_max=(0.0, 1.0))
    assert exc.value.field == "u_min"


def test_a_rate_limit_that_cannot_reach_the_input_box_from_rest_is_refused():
    with pytest.raises(ValidationError, match="include 0") as exc:
        Spec(u_min=(0.05, -1.0), u_max=(0.2, 1.0), constraints=(RATE_LIMIT,))
    assert exc.value.field == "constraints[0].max_rate"
    assert "u_min [0.05, -1.0]" in exc.value.message and "[2.5, 1.0]" in exc.value.message
    # reachable in one step, soft, or a box with 0 in it: accepted, however slow
    Spec(u_min=(0.01, -1.0), u_max=(0.2, 1.0), constraints=(RATE_LIMIT,))
    Spec(u_min=(0.05, -1.0), u_max=(0.2, 1.0), constraints=({**RATE_LIMIT, "soft": True},))
    Spec(constraints=({"kind": "rate_limit", "max_rate": [1e-3, 1e-3]},))


@pytest.mark.parametrize("key", ["half_width", "heading"])
def test_a_hard_corridor_without_room_is_refused(key):
    bad = {"kind": "corridor", "half_width": 0.05, "heading": 0.3, key: 0.0}
    with pytest.raises(ValidationError, match="leaves no room") as exc:
        Spec(constraints=(bad,))
    assert exc.value.field == f"constraints.corridor.{key}"
    Spec(constraints=({**bad, "soft": True},))  # a penalty: kept


def test_reference_inputs_outside_the_hard_bounds_are_refused_before_a_solve():
    ref = circle(0.15, 0.2, DT, 30)
    with pytest.raises(ValidationError, match="outside the bounds") as exc:
        MPC(Spec(u_max=(0.1, 2.84)), ref)
    assert exc.value.field == "reference.u_d"


def test_a_keep_out_over_the_start_is_refused_before_a_solve():
    spec = Spec(horizon=5, constraints=({**POST, "centre": [0.03, 0.0]},))
    mpc = MPC(spec, LINE)
    solved = failing(mpc, lambda k: False)
    with pytest.raises(ValidationError, match="overlaps the start") as exc:
        closed_loop(mpc, KinematicPlant("turtlebot3"), LINE, start=(0.0, 0.0, 0.0))
    assert exc.value.field == "constraints[0].centre"
    assert solved == []


def test_gmpc_run_with_collision_steps_prints_one_warning_and_the_count(tmp_path, capsys,
                                                                        recwarn):
    from gmpc.cli import main

    # a post coming head-on at 1 m/s: no fallback can avoid it (every solve over the budget)
    # (interpreted step: no C compilation on a cold cache)
    (tmp_path / "spec.toml").write_text('[solver_options]\ncodegen = false\n'
                                        '[[constraints]]\nkind = "obstacle"\n'
                                        'centre = [1.0, 0.0]\nradius = 0.05\n'
                                        'velocity = [-1.0, 0.0]\n', encoding="utf-8")
    code = main(["run", "--spec", str(tmp_path / "spec.toml"), "--horizon", "5",
                 "--reference", "from_inputs", "--inputs", "0.2,0", "--steps", "100",
                 "--time-budget", "1e-9", "--out", str(tmp_path / "run")])
    out, _ = capsys.readouterr()
    assert code == 0
    n = RunRecord.load(tmp_path / "run").summary()["collision_steps"]
    assert n > 0 and f"collision steps {n} ->" in out
    # shown once after the run (pytest records what the command shows)
    shown = [w for w in recwarn if issubclass(w.category, CollisionWarning)]
    assert len(shown) == 1 and f"inside a keep-out on {n} of 100 steps" in str(shown[0].message)


@pytest.mark.parametrize("key, start, words", [
    ("half_width", (0.0, 0.03, 0.0), "0.03 m beside the reference path"),
    ("heading", (0.0, 0.0, 0.5), "0.5 rad off the reference heading"),
], ids=["lateral", "heading"])
def test_a_start_a_hard_corridor_cannot_take_in_is_refused_before_a_solve(key, start, words):
    # one step moves 4.4 mm and turns 0.057 rad at most (0.22 m/s, 2.84 rad/s, 20 ms)
    corridor = {"kind": "corridor", "half_width": 0.02, "heading": 0.4}
    mpc = MPC(Spec(horizon=5, constraints=(corridor,)), LINE)
    solved = failing(mpc, lambda k: False)
    with pytest.raises(ValidationError, match="cannot enter a hard corridor") as exc:
        closed_loop(mpc, KinematicPlant("turtlebot3"), LINE, start=start, steps=3)
    assert exc.value.field == f"constraints[0].{key}" and words in exc.value.message
    assert solved == []
    # within one step's reach, or a soft corridor: it runs
    near = (0.0, 0.024, 0.0) if key == "half_width" else (0.0, 0.0, 0.45)
    assert closed_loop(mpc, KinematicPlant("turtlebot3"), LINE, start=near, steps=3).steps == 3
    soft = MPC(Spec(horizon=5, constraints=({**corridor, "soft": True},)), LINE)
    assert closed_loop(soft, KinematicPlant("turtlebot3"), LINE, start=start, steps=3).steps == 3
