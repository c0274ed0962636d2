"""The timing harness (issue 6): record schema, official mode, Markdown, scaling table.

Timings are printed by ``gmpc bench``, never asserted; these tests check the harness.
"""

from __future__ import annotations

import json

import pytest

from gmpc.bench import horizon_scaling, run, to_markdown
from gmpc.cli import main

KEYS = {"formulation", "scheme", "backend", "solver", "mode", "horizon", "build_s",
        "first_call_s", "median_s", "p95_s", "max_s", "solver_median_s", "steps"}


@pytest.fixture(scope="module")
def quick():
    return run(quick=True, steps=20, progress=False)


@pytest.mark.extra("mujoco")  # the closed-loop timings on MuJoCo
def test_records_hold_every_key_and_consistent_statistics(quick):
    m = quick["machine"]
    assert {"cpu", "cores", "python", "packages"} <= set(m)
    assert m["packages"]["casadi"] and m["packages"]["cvxpy"]
    for r in quick["results"]:
        assert KEYS <= set(r)
        assert r["mode"] in ("built_once", "official", "constrained")
        assert 0 < r["median_s"] <= r["max_s"] and r["p95_s"] <= r["max_s"]
        assert r["steps"] >= 19 and r["build_s"] > 0 and r["first_call_s"] > 0
        if r["mode"] == "built_once":  # each step's fastest of its passes
            assert r["median_s"] <= r["median_single_s"] and r["p95_s"] <= r["p95_single_s"]
    modes = {(r["formulation"], r["mode"]) for r in quick["results"]}
    assert {("gmpc", "official"), ("nmpc_euler", "official"), ("gmpc", "built_once")} <= modes
    cons = [r for r in quick["results"] if r["mode"] == "constrained"]
    assert [(r["formulation"], r["solver"]) for r in cons] == [
        ("gmpc", "daqp"), ("nmpc_euler", "sqp_rti"), ("nmpc_lie", "sqp_rti")]
    assert cons[0]["fused"] is True and all(r["failures"] >= 0 for r in cons)
    daqp = [r for r in quick["results"] if r["solver"] == "daqp" and r["mode"] == "built_once"]
    assert daqp and daqp[0]["fused"] is True and daqp[0]["transcription"] == "condensed"


@pytest.mark.extra("mujoco")  # the closed-loop timings on MuJoCo
def test_markdown_names_the_machine_and_the_speedup(quick):
    md = to_markdown(quick)
    assert md.startswith("Machine: ")
    assert "faster." in md and "official rebuild-per-step" in md
    assert md.count("\n| gmpc |") + md.count("\n| nmpc_") == len(quick["results"])


def test_horizon_scaling_ratio_and_verdict():
    rec = [{"formulation": "gmpc", "mode": "built_once", "backend": "casadi", "solver": s,
            "transcription": "condensed", "horizon": n, "median_s": t}
           for s, n, t in [("a", 10, 1.0), ("a", 50, 4.0), ("b", 10, 1.0), ("b", 50, 6.0),
                           ("c", 10, 1.0)]]
    out = {d["solver"]: d for d in horizon_scaling(rec)}
    assert set(out) == {"a", "b"}  # c has no N = 50 point
    assert out["a"]["ratio"] == pytest.approx(4.0) and out["a"]["linear"]
    assert out["b"]["ratio"] == pytest.approx(6.0) and not out["b"]["linear"]


@pytest.mark.extra("mujoco")  # the closed-loop timings on MuJoCo
def test_cli_bench_writes_json_and_markdown(tmp_path, monkeypatch, capsys, quick):
    import gmpc.bench as bench

    monkeypatch.setattr(bench, "run", lambda quick=False: quick_data)
    quick_data = quick
    out = tmp_path / "b.json"
    assert main(["bench", "--quick", "--out", str(out)]) == 0
    data = json.loads(out.read_text())  # strict JSON: a solver time it lacks is null
    assert len(data["results"]) == len(quick["results"])
    for got, want in zip(data["results"], quick["results"], strict=True):
        for key, value in want.items():
            assert got[key] == (None if value != value else value)
    assert out.with_suffix(".md").read_text() == to_markdown(quick)
    assert "wrote" in capsys.readouterr().out


def test_targets_take_the_best_setup_and_the_worst_formulation():
    from gmpc.bench import targets

    def row(f, s, n, med, build=0.05, first=0.001, p95=None, compiled=False):
        return {"formulation": f, "solver": s, "mode": "built_once", "horizon": n,
                "median_s": med, "p95_s": p95 if p95 is not None else 1.5 * med,
                "build_s": 2 * build, "first_call_s": 2 * first, "build_cpu_s": build,
                "first_call_cpu_s": first, "compiled": compiled, "transcription": "condensed"}

    res = [row("gmpc", "daqp", 10, 4e-5), row("gmpc", "rti", 10, 2.5e-5, compiled=True),
           row("nmpc_lie", "rti", 50, 3e-4, build=0.08),
           row("nmpc_euler", "rti", 50, 1e-4, build=0.3, first=0.002, p95=5e-4),
           row("gmpc", "daqp", 50, 3e-4, build=0.09, first=0.007)]
    data = {"results": res, "extra": {"batch_monte_carlo": {"runs": 100,
                                                            "batch_runs_per_s": 160.0}}}
    got = {g["target"]: g for g in targets(data)}
    g10 = got["GMPC N=10 median <= 0.03 ms"]
    assert g10["met"] is True and g10["value"] == pytest.approx(0.025)  # the best setup
    assert "C" in g10["row"].split()
    assert got["nmpc_lie RTI N=50 median <= 0.25 ms"]["met"] is False
    assert got["GMPC N=50 median <= 0.2 ms"]["met"] is False  # 0.3 ms, its only row
    assert "nmpc_euler RTI N=10 median <= 0.04 ms" in got
    assert got["nmpc_euler RTI N=10 median <= 0.04 ms"]["met"] is None  # no such row
    build = got["build N=50 <= 0.1 s CPU, every formulation (RTI; GMPC's default daqp)"]
    assert build["met"] is False and build["value"] == pytest.approx(300.0)  # the worst
    first = got["first call N=50 <= 5 ms CPU, every formulation (RTI; GMPC's default daqp)"]
    assert first["value"] == pytest.approx(7.0) and first["row"].startswith("gmpc daqp")
    assert got["  p95 <= 2x median (GMPC N=10)"]["met"] is True  # the picked row's tail
    assert got["  p95 <= 2x median (GMPC N=10)"]["value"] == pytest.approx(1.5)
    batch = [g for g in got.values() if g["target"].startswith("batch GMPC")]
    assert len(batch) == 1 and batch[0]["met"] is True
    assert not any(g["target"].startswith("batch nmpc_lie") for g in got.values())


def test_a_tail_target_takes_the_setup_with_the_best_tail_within_the_median():
    from gmpc.bench import targets

    def row(med, p95, variant=""):
        return {"formulation": "nmpc_lie", "solver": "rti", "mode": "built_once",
                "horizon": 50, "median_s": med, "p95_s": p95, "build_s": 0.05,
                "first_call_s": 1e-3, "compiled": True, "transcription": "riccati",
                "variant": variant}

    # the exact step (fastest median, long tail), a bounded one (short tail) and one whose
    # tail is short but whose median misses the target (not taken)
    res = [row(8.5e-5, 2.6e-4), row(8.7e-5, 1.4e-4, "clip(4)"), row(3e-4, 3.1e-4, "slow")]
    got = {g["target"]: g for g in targets({"results": res, "extra": {}})}
    med = got["nmpc_lie RTI N=50 median <= 0.25 ms"]
    assert med["met"] and "clip" not in med["row"]  # the fastest median
    tail = got["  p95 <= 2x median (nmpc_lie RTI N=50)"]
    assert tail["met"] and tail["row"].endswith("clip(4)")
    assert tail["value"] == pytest.approx(1.4e-4 / 8.7e-5)


def test_the_batch_targets_judge_their_own_workload_only_and_the_defaults_rows():
    from gmpc.bench import _combos, _variant, targets

    def row(n, med, variant):
        return {"formulation": "gmpc", "solver": "daqp" if n == 10 else "rti",
                "mode": "built_once", "horizon": n, "median_s": med, "p95_s": med,
                "build_s": 0.1, "first_call_s": 0.001, "build_cpu_s": 0.05,
                "first_call_cpu_s": 0.001, "compiled": True, "transcription": "condensed",
                "variant": variant}

    data = {"results": [row(10, 2e-5, "defaults"), row(50, 6e-5, "defaults")],
            "extra": {"batch_monte_carlo": {"runs": 20, "batch_runs_per_s": 60.0,
                                            "solver": "daqp"},
                      "batch_monte_carlo_rti": {"runs": 100, "batch_runs_per_s": 120.0}}}
    got = {g["target"]: g for g in targets(data)}
    gmpc = next(g for k, g in got.items() if k.startswith("batch GMPC"))
    assert gmpc["met"] is None and "not the target's workload" in gmpc["row"]  # 20 runs
    assert next(g for k, g in got.items() if k.startswith("batch nmpc_lie"))["met"] is True
    assert got["GMPC defaults N=10 median <= 0.025 ms"]["met"] is True
    ratio = got["GMPC defaults N=50 median <= 2.5x N=10"]
    assert ratio["value"] == pytest.approx(3.0) and ratio["met"] is False
    # a defaults row for every formulation, in the quick bench too
    labels = {(s.formulation, _variant(s)) for s, _ in _combos(quick=True)}
    assert {("gmpc", "defaults"), ("nmpc_lie", "defaults"), ("nmpc_euler", "defaults")} <= labels
