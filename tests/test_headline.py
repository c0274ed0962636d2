"""The README's headline numbers are rendered from the benchmark output, never typed."""

import json
from pathlib import Path

import pytest

from gmpc.errors import ValidationError
from gmpc.headline import BLOCKS, main_headline, render, targets, update

ROOT = Path(__file__).resolve().parents[1]


def _row(form, solver, median, mode="built_once", transcription="condensed", horizon=10):
    return {"formulation": form, "scheme": "s", "backend": "casadi", "solver": solver,
            "transcription": transcription, "fused": True, "mode": mode, "horizon": horizon,
            "build_s": 0.02, "first_call_s": 1e-3, "median_s": median, "p95_s": 2 * median,
            "max_s": 3 * median, "solver_median_s": median / 2, "steps": 100}


SYNTHETIC = {"machine": {"cpu": "X", "cores": 2, "python": "3.11", "packages": {}},
             "results": [_row("gmpc", "daqp", 1e-4), _row("gmpc", "qpoases", 4e-4),
                         _row("gmpc", "daqp", 5e-4, horizon=50),
                         _row("nmpc_euler", "ipopt", 4e-3, transcription="multiple"),
                         _row("gmpc", "qpoases", 0.040, mode="official", transcription="-"),
                         _row("nmpc_euler", "ipopt", 0.050, mode="official",
                              transcription="-")],
             "extra": {"closed_loop_1000_steps_s": 0.2,
                       "batch_monte_carlo": {"runs": 100, "batch_runs_per_s": 50.0,
                                             "sequential_runs_per_s": 5.0, "speedup": 10.0}}}


def test_blocks_compute_the_ratios_from_the_rows():
    b = render(SYNTHETIC)
    assert "GMPC is 10x (qpOASES, the official preset) to 40x (fused DAQP" in b["fig9"]
    assert "gives 40.00 vs 50.00 ms, a ratio of 1.2" in b["fig9"]
    assert "**400x** faster per step (0.100 vs 40.00 ms)" in b["bench-summary"]
    assert "50.0 runs/s batched" in b["bench-summary"]
    table = b["bench-table"].splitlines()
    assert table[0] == "Machine: X, 2 cores, Python 3.11, casadi ?, cvxpy ?."
    # N = 10 rows sorted by median within a formulation, the N = 50 median beside
    assert table[4].startswith("| gmpc/s | casadi / daqp (condensed, fused) | 0.100 | 0.200 |")
    assert table[4].endswith("| 20 | 0.500 |")
    assert table[5].startswith("| gmpc/s | casadi / qpoases (condensed) | 0.400 |")


def test_readme_blocks_match_the_committed_benchmark_output(capsys):
    assert main_headline(ROOT / "README.md", ROOT / "benchmarks" / "results.json",
                         ROOT / "benchmarks" / "demo.json", check=True) == 0, \
        capsys.readouterr().out
    files = targets(ROOT / "README.md")
    assert files[0] == ROOT / "README.md" and ROOT / "docs" / "benchmarks.md" in files
    text = "".join(p.read_text() for p in files)
    for name in [*BLOCKS, "demo-fig5", "demo-fig6"]:
        assert f"<!-- headline:{name} -->" in text
    readme = (ROOT / "README.md").read_text()  # the README's own headline numbers
    assert all(f"<!-- headline:{n} -->" in readme for n in ("demo-fig5", "bench-summary"))


def test_blocks_spread_over_the_readme_and_docs_pages(tmp_path, capsys):
    res = tmp_path / "results.json"
    res.write_text(json.dumps(SYNTHETIC))
    names = list(BLOCKS)
    readme, page = tmp_path / "README.md", tmp_path / "docs" / "benchmarks.md"
    page.parent.mkdir()
    readme.write_text(f"# r\n<!-- headline:{names[0]} -->\nold\n<!-- /headline:{names[0]} -->\n")
    with pytest.raises(ValidationError, match="no block for"):  # the others stand nowhere
        main_headline(readme, res, None)
    assert "old" in readme.read_text()  # nothing written before the check
    page.write_text("\n".join(f"<!-- headline:{n} -->\nold\n<!-- /headline:{n} -->"
                              for n in names))  # the first block in both files
    assert main_headline(readme, res, None, check=True) == 1
    assert main_headline(readme, res, None) == 0
    blocks = render(SYNTHETIC)
    assert blocks[names[0]] in readme.read_text() and blocks[names[0]] in page.read_text()
    assert all(blocks[n] in page.read_text() for n in names)
    assert main_headline(readme, res, None, check=True) == 0
    assert "match" in capsys.readouterr().out


def test_stale_or_missing_blocks_are_reported(tmp_path, capsys):
    readme = tmp_path / "README.md"
    readme.write_text(update("\n".join(f"<!-- headline:{n} -->\nold\n<!-- /headline:{n} -->"
                                       for n in BLOCKS), render(SYNTHETIC)))
    res = tmp_path / "results.json"
    res.write_text(json.dumps(SYNTHETIC))
    assert main_headline(readme, res, None, check=True) == 0
    syn2 = json.loads(res.read_text())
    syn2["results"][0]["median_s"] = 2e-4
    res.write_text(json.dumps(syn2))
    assert main_headline(readme, res, None, check=True) == 1
    assert "differ" in capsys.readouterr().out
    assert main_headline(readme, res, None) == 0
    assert main_headline(readme, res, None, check=True) == 0
    with pytest.raises(ValidationError, match="headline"):
        update("no markers", {"fig9": "x"})


def test_demo_block_renders_the_recorded_summary_and_claims():
    entry = {"seeds": 2, "summary": [
        {"label": "GMPC", "n_runs": 2, "n_errors": 0, "e_p_rmse_mean": 0.0345,
         "e_p_rmse_std": 0.016, "e_R_rmse_mean": 0.06, "e_R_rmse_std": None,
         "t_conv_e_p_s_mean": 3.5, "t_conv_e_p_s_std": 1.5, "t_conv_e_p_s_n": 2,
         "controller_time_median_s_mean": 1.08e-4, "controller_time_median_s_std": 3e-6}],
        "claims": [{"text": "GMPC beats FBC", "lhs_value": 0.0345, "op": "<",
                    "rhs_value": 0.0489, "holds": True}]}
    block = render(SYNTHETIC, {"fig6": entry})["demo-fig6"].splitlines()
    assert block[0] == ("| label | runs | e_p RMSE [m] | e_R RMSE [rad] | t conv e_p [s] | "
                        "ctrl median [ms] |")
    assert block[2] == ("| GMPC | 2 | 0.0345 ± 0.016 | 0.06 | 3.5 ± 1.5 | "
                        "0.108 ± 0.003 |")
    assert block[-1] == "- claim holds: GMPC beats FBC (0.0345 < 0.0489)"
