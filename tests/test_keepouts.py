"""Keep-out geometry (gmpc.kinds.shapes, gmpc.kinds.keepout): circle, convex polygon, ellipse."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from gmpc import Spec
from gmpc.compile import ocp_of
from gmpc.errors import ValidationError
from gmpc.kinds import parse
from gmpc.kinds.keepout import check_start, clearance_now
from gmpc.kinds.measure import evaluate
from gmpc.kinds.shapes import Circle, Ellipse, Polygon
from gmpc.lie import se2
from gmpc.plants.kinematic import KinematicPlant

SQUARE = [[0.5, 0.2], [0.6, 0.2], [0.6, 0.3], [0.5, 0.3]]
POLY = {"kind": "polygon", "vertices": SQUARE, "margin": 0.01}
ELL = {"kind": "ellipse", "centre": [0.5, 0.2], "axes": [0.08, 0.03], "angle": 0.4,
       "margin": 0.01}
SHAPES = {
    "circle": Circle(0.3),
    "polygon": Polygon(Polygon.orient([[0.0, 0.0], [1.0, 0.1], [1.2, 1.0], [-0.2, 1.4]])),
    "ellipse": Ellipse(0.6, 0.2, 0.7),
    "thin_ellipse": Ellipse(0.05, 0.01, -1.2),
}


def _boundary_dense(shape, n=100_000):
    if isinstance(shape, Polygon):
        v = np.asarray(shape.vertices)
        s = np.linspace(0.0, 1.0, n // len(v))[:, None]
        return np.vstack([a + s * (b - a) for a, b in zip(v, np.roll(v, -1, axis=0),
                                                           strict=True)])
    return shape.boundary(n)


@pytest.mark.parametrize("name", SHAPES)
def test_signed_distance_is_exact_and_its_symbolic_form_equal(name):
    shape = SHAPES[name]
    rng = np.random.default_rng(1)
    q = rng.normal(size=(200, 2)) * 1.3 * shape.extent
    sd = shape.signed_distance(q)
    b = _boundary_dense(shape)
    brute = np.min(np.hypot(q[:, None, 0] - b[None, :, 0], q[:, None, 1] - b[None, :, 1]),
                   axis=1)
    assert np.allclose(np.abs(sd), brute, atol=1e-6 * (1 + shape.extent))
    inside = np.array([_inside(shape, x) for x in q])
    assert np.array_equal(sd < 0, inside)
    x = ca.SX.sym("x", 2)
    f = ca.Function("sd", [x], [shape.sd_expr(x)])
    assert np.allclose([float(f(p)) for p in q], sd, atol=1e-7 * (1 + shape.extent))


def _inside(shape, p):
    if isinstance(shape, Circle):
        return np.hypot(*p) < shape.radius
    if isinstance(shape, Ellipse):
        c, s = np.cos(shape.angle), np.sin(shape.angle)
        u = np.array([c * p[0] + s * p[1], -s * p[0] + c * p[1]])
        return (u[0] / shape.a) ** 2 + (u[1] / shape.b) ** 2 < 1
    v = np.asarray(shape.vertices)
    e = np.roll(v, -1, axis=0) - v
    return bool(np.all(e[:, 0] * (p[1] - v[:, 1]) - e[:, 1] * (p[0] - v[:, 0]) > 0))


@pytest.mark.parametrize("name", SHAPES)
def test_gradient_is_the_finite_difference_and_a_unit_vector(name):
    shape = SHAPES[name]
    rng = np.random.default_rng(2)
    q = rng.normal(size=(60, 2)) * 1.3 * shape.extent
    sd = shape.signed_distance(q)
    q = q[np.abs(sd) > 1e-3 * shape.extent]  # away from the boundary (and its kinks)
    g = shape.gradient(q)
    h = 1e-7 * shape.extent
    fd = np.column_stack([(shape.signed_distance(q + [h, 0]) - shape.signed_distance(q - [h, 0]))
                          / (2 * h),
                          (shape.signed_distance(q + [0, h]) - shape.signed_distance(q - [0, h]))
                          / (2 * h)])
    ok = np.linalg.norm(fd - g, axis=1) < 1e-5
    assert ok.mean() > 0.95  # a polygon's inside has ridges where two faces are as near
    assert np.allclose(np.linalg.norm(g, axis=1), 1.0)


@pytest.mark.parametrize("name", SHAPES)
def test_the_supporting_half_plane_holds_the_shape_and_touches_it(name):
    shape = SHAPES[name]
    x = ca.SX.sym("x", 2)
    n_, b_ = shape.support_expr(x)
    f = ca.Function("support", [x], [n_, b_])
    rng = np.random.default_rng(3)
    rim = _boundary_dense(shape, 4000)
    for p in rng.normal(size=(40, 2)) * 1.5 * shape.extent:
        n, b = (np.asarray(v, dtype=float).ravel() for v in f(p))
        assert np.isclose(np.linalg.norm(n), 1.0)
        assert np.max(rim @ n) <= b[0] + 1e-9  # the shape lies in n.p <= b
        assert np.max(rim @ n) >= b[0] - 1e-4 * shape.extent  # and touches it
        sd = shape.signed_distance(p[None])[0]
        if sd > 0:  # outside: the half-plane's distance is the exact one
            assert np.isclose(n @ p - b[0], sd, atol=1e-7)


def test_a_polygon_is_convex_in_either_orientation_and_checked():
    a = parse([POLY])[0]
    b = parse([{**POLY, "vertices": SQUARE[::-1]}])[0]
    xy = np.array([[0.7, 0.25], [0.55, 0.25], [0.45, 0.1]])
    assert np.allclose(a.clearance(xy, [0, 0, 0]), [0.1, -0.05, np.hypot(0.05, 0.1)])
    assert np.allclose(a.clearance(xy, [0, 0, 0]), b.clearance(xy, [0, 0, 0]))
    for bad, words in ((SQUARE[:2], "at least 3 points"),
                       ([[0, 0], [1, 0], [0.2, 0.2], [0, 1]], "convex"),
                       ([[0, 0], [1, 0], [2, 0]], "convex"),
                       ([[0, 0], [1, 1], [1, 0], [0, 1]], "convex")):
        with pytest.raises(ValidationError) as exc:
            Spec(constraints=({**POLY, "vertices": bad},))
        assert exc.value.field == "constraints.polygon.vertices" and words in str(exc.value)
    with pytest.raises(ValidationError) as exc:
        Spec(constraints=({**POLY, "vertices": [["0.5", 0.2], [0.6, 0.2], [0.6, 0.3]]},))
    assert exc.value.field == "constraints.polygon.vertices[0]"


def test_an_ellipse_is_checked():
    for key, value in (("axes", [0.1, 0.0]), ("axes", 0.1), ("angle", "0.3"),
                       ("centre", 0.5), ("velocity", [1e9, 0])):
        with pytest.raises(ValidationError) as exc:
            Spec(constraints=({**ELL, key: value},))
        assert exc.value.field == f"constraints.ellipse.{key}"


def test_moving_keep_outs_of_every_shape_move_with_their_velocity():
    v = [0.1, -0.05]
    for entry in (POLY, ELL, {"kind": "obstacle", "centre": [0.5, 0.2], "radius": 0.03}):
        still, moving = parse([entry, {**entry, "velocity": v}])
        xy = np.array([[1.0, 1.0]])
        for t in (0.0, 0.7, 3.0):
            shifted = xy - t * np.asarray(v)
            assert moving.clearance(xy, [t]) == pytest.approx(still.clearance(shifted, [0.0]),
                                                              abs=1e-12)


def test_every_consumer_asks_the_interface():
    decls = parse([POLY, ELL])
    # the plant's clearance and the start check
    plant = KinematicPlant("turtlebot3", start=(0.75, 0.25, 0.0), obstacles=decls)
    assert np.allclose(plant.clearance, [0.15, decls[1].clearance([[0.75, 0.25]], [0])[0]])
    assert np.allclose(clearance_now(se2.from_xytheta(np.array([0.75, 0.25, 0.0])), 0.0,
                                     decls), plant.clearance)
    with pytest.raises(ValidationError) as exc:
        check_start(decls, (0.605, 0.25))  # inside the polygon's margin
    assert exc.value.field == "constraints[0].vertices" and "polygon at" in str(exc.value)
    check_start(decls, (0.65, 0.25))
    # the run tables' clearance columns and violations
    t = np.array([0.0, 0.02])
    pose = np.array([[0.75, 0.25, 0.0], [0.605, 0.25, 0.0]])
    m = evaluate(decls, t, pose, pose, np.zeros((2, 2)), 0.02)
    assert m["clearance"].shape == (2, 2)
    assert m["clearance"][1, 0] == pytest.approx(0.005)
    assert m["violation"][1] == pytest.approx(0.005)


def test_plots_draw_each_shape(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from analysis.plots import plot_obstacles

    fig, ax = plt.subplots()
    plot_obstacles(ax, [POLY, ELL, {**ELL, "margin": 0.0, "velocity": [1.0, 0.0]}], t=0.5)
    assert len(ax.patches) == 5  # two margins and three shapes
    moved = ax.patches[-1]
    verts = (moved.get_transform() - ax.transData).transform(moved.get_path().vertices)
    assert np.allclose(verts.mean(axis=0), [1.0, 0.2], atol=1e-2)  # 0.5 m along x
    plt.close(fig)


def test_mujoco_scenes_hold_each_shape():
    from dm_tasks.physics import Physics
    from gmpc.robots import get_robot

    phys = Physics.from_robot(get_robot("turtlebot3"),
                              obstacles=[POLY, {**ELL, "velocity": [0.1, 0.0]}])
    m = phys.model
    names = [m.id2name(i, "geom") for i in range(m.ngeom)]
    g0, g1 = names.index("obstacle_0"), names.index("obstacle_1")
    assert m.geom_type[g0] == 7 and m.geom_type[g1] == 4  # mesh, ellipsoid
    phys.forward()
    assert np.allclose(phys.data.geom_xpos[g0, :2], [0.55, 0.25], atol=1e-9)
    phys.move_obstacles(2.0)
    phys.forward()
    assert np.allclose(phys.data.geom_xpos[g1, :2], [0.7, 0.2], atol=1e-12)
    assert np.allclose(m.geom_size[g1], [0.08, 0.03, 0.15])


@pytest.mark.parametrize("form", ["gmpc", "nmpc_euler", "nmpc_lie"])
def test_every_formulation_takes_polygons_and_ellipses(form):
    ocp = ocp_of(Spec(formulation=form, constraints=(POLY, ELL)))
    assert {"obstacle_0", "obstacle_1"} <= set(ocp.term_names())
    assert (ocp.nonlinearity() is None) == (form == "gmpc")


# ---------------------------------------------------------------------------- stalls
def test_a_robot_waiting_in_front_of_a_keep_out_while_the_reference_goes_on_is_stalled():
    from gmpc.kinds.keepout import STALL_WINDOW_S, stalled

    t = np.arange(200) * 0.02
    ref = np.column_stack([0.15 * t, np.zeros_like(t), np.zeros_like(t)])
    wall = parse([{"kind": "polygon", "vertices": [[0.3, -0.1], [0.4, -0.1], [0.4, 0.1],
                                                   [0.3, 0.1]]}])
    tracking = ref.copy()
    assert not stalled(wall, t, tracking, ref).any()  # drives through: never behind
    waiting = ref.copy()
    waiting[:, 0] = np.minimum(ref[:, 0], 0.29)  # stops 1 cm in front of the face
    s = stalled(wall, t, waiting, ref)
    behind = np.hypot(*(waiting[:, :2] - ref[:, :2]).T)
    first = np.argmax(s)
    assert s.sum() > 50 and behind[first] > 0.02
    assert t[first] <= t[np.argmax(behind > 0.02)] + STALL_WINDOW_S + 1e-9
    assert not stalled(parse([{**wall[0].to_dict(), "vertices": [[3.0, 1.0], [3.1, 1.0],
                                                                 [3.1, 1.1]]}]),
                       t, waiting, ref).any()  # behind, but no keep-out near: not a stall


def test_a_remaining_stall_is_warned_about_and_counted_in_the_summary():
    from gmpc import MPC, closed_loop
    from gmpc.errors import StallWarning
    from gmpc.references import circle

    ref = circle(0.15, 0.2, 0.02, 300)
    q = ref.xytheta[120]
    ahead, left = np.array([np.cos(q[2]), np.sin(q[2])]), np.array([-np.sin(q[2]), np.cos(q[2])])
    c = q[:2] + 0.005 * left
    square = [(c + 0.04 * (a * ahead + b * left)).tolist()
              for a, b in ((-1, -1), (1, -1), (1, 1), (-1, 1))]
    spec = Spec(horizon=30, constraints=({"kind": "polygon", "vertices": square,
                                          "margin": 0.005},))
    plant = KinematicPlant("turtlebot3", obstacles=spec.constraints)
    with pytest.warns(StallWarning, match="stalled in front of a keep-out"):
        rec = closed_loop(MPC(spec, ref), plant, ref, start=(0.0, 0.0, 0.0))
    s = rec.summary()
    assert s["stall_steps"] > 0 and s["collision_steps"] == 0
    assert rec.to_frame()["clearance_0"].min() == pytest.approx(s["clearance_min"])


def test_an_ellipse_s_inside_near_its_long_axis_is_measured_to_the_near_side():
    e = Ellipse(2.0, 1.0, 0.3)
    c, s = np.cos(0.3), np.sin(0.3)
    local = np.array([[0.0, 0.0], [0.5, 0.001], [1.0, 0.0], [-1.4, -0.01]])
    q = local @ np.array([[c, s], [-s, c]])  # into the world frame
    b = _boundary_dense(e, 400_000)
    brute = np.min(np.hypot(q[:, None, 0] - b[None, :, 0], q[:, None, 1] - b[None, :, 1]), axis=1)
    np.testing.assert_allclose(-e.signed_distance(q), brute, atol=1e-7)
    x = ca.SX.sym("x", 2)
    f = ca.Function("sd", [x], [e.sd_expr(x)])
    np.testing.assert_allclose([-float(f(p)) for p in q], brute, atol=1e-7)
