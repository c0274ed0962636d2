"""Issue #25 (files): nothing gmpc did not write is deleted, one lock for every writer,
resume keyed on the computed import closure, readers racing writers never get a mix,
foreign or torn folders and undrawable runs give one clear error, animations are bounded.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from PIL import Image

from analysis import animate, fingerprint
from analysis import experiment as ex
from analysis.gif_stream import StreamingGifWriter
from analysis.plots import run_figures
from analysis.tables import load_tables
from gmpc import fsio
from gmpc.cli import main, run_lock
from gmpc.errors import ValidationError
from gmpc.record import RunRecord


def _one_line_error(capsys, code, *needles):
    out, err = capsys.readouterr()
    assert code == 2, err
    assert out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("gmpc: error: "), lines[0]
    for n in needles:
        assert n in lines[0], lines[0]
    assert "Traceback" not in err


def _small(**kw):
    return {"name": "small", "seeds": 1,
            "reference": {"kind": "circle", "mu": 0.15, "omega": 0.2, "duration": 0.2},
            "controllers": [{"label": "FBC", "controller": "fbc"}], **kw}


RUN = ["run", "--formulation", "fbc", "--steps", "3"]


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("io") / "run"
    assert main(RUN[:-1] + ["20", "--out", str(out)]) == 0
    return out


@pytest.fixture(scope="module")
def exp_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("io") / "exp"
    ex.run_experiment(ex.Experiment.from_dict(_small()), out, progress=False, figures=False)
    return out


# ---------------------------------------------------------------------------- data loss
def test_run_out_refuses_a_folder_of_the_users_own_files(tmp_path, capsys):
    own = tmp_path / "mine"
    own.mkdir()
    (own / "thesis.tex").write_text("years of work")
    (own / "data").mkdir()
    (own / "data" / "x.csv").write_text("1,2")
    code = main(RUN + ["--out", str(own)])
    _one_line_error(capsys, code, "--out:", "thesis.tex", "--force")
    assert (own / "thesis.tex").read_text() == "years of work"
    assert (own / "data" / "x.csv").is_file() and not (own / "steps.csv").exists()
    assert main(RUN + ["--out", str(own), "--force"]) == 0  # asked for: replaced
    assert not (own / "thesis.tex").exists() and (own / "steps.csv").is_file()


def test_run_out_replaces_its_own_run_folder_and_an_empty_one(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(RUN + ["--out", str(out)]) == 0
    first = fsio.verify_manifest(out)["token"]
    assert main(RUN + ["--out", str(out)]) == 0  # a gmpc run folder: replaced
    assert fsio.verify_manifest(out)["token"] != first
    empty = tmp_path / "empty"
    empty.mkdir()
    assert main(RUN + ["--out", str(empty)]) == 0
    (out / "notes.txt").write_text("mine")  # a file dropped into a run folder is kept
    capsys.readouterr()
    code = main(RUN + ["--out", str(out)])
    _one_line_error(capsys, code, "notes.txt")
    assert (out / "notes.txt").read_text() == "mine"


def test_run_out_refuses_an_experiment_folder_its_runs_and_one_of_its_runs(exp_dir, capsys):
    runs = sorted((exp_dir / "runs").iterdir())
    before = {p.name for p in exp_dir.iterdir()}
    for target, needle in ((exp_dir, "experiment's folder"), (exp_dir / "runs", "runs"),
                           (runs[0], "run of an experiment")):
        code = main(RUN + ["--out", str(target)])
        _one_line_error(capsys, code, "--out:", needle, "--force")
    assert {p.name for p in exp_dir.iterdir()} == before
    assert sorted((exp_dir / "runs").iterdir()) == runs
    assert len(load_tables(exp_dir)["runs"]) == 1  # intact


def test_run_out_naming_an_existing_file_is_refused(tmp_path, capsys):
    f = tmp_path / "results.csv"
    f.write_text("a,b\n1,2\n")
    code = main(RUN + ["--out", str(f), "--force"])  # not even with --force
    _one_line_error(capsys, code, "exists and is not a folder")
    assert f.read_text() == "a,b\n1,2\n"


def test_the_library_save_refuses_a_foreign_folder_too(tmp_path, run_dir):
    rec = RunRecord.load(run_dir)
    own = tmp_path / "mine"
    own.mkdir()
    (own / "keep.txt").write_text("x")
    with pytest.raises(ValidationError, match="keep.txt"):
        rec.save(own)
    assert (own / "keep.txt").is_file()
    rec.save(own, force=True)
    assert RunRecord.load(own).steps == rec.steps


def test_experiment_out_refuses_a_run_folder_and_files_it_would_replace(tmp_path, run_dir,
                                                                         capsys):
    exp = ex.Experiment.from_dict(_small())
    with pytest.raises(ValidationError, match="is a gmpc run folder"):
        ex.run_experiment(exp, run_dir, progress=False, figures=False)
    assert RunRecord.load(run_dir).steps == 20  # untouched
    mine = tmp_path / "mine"
    (mine / "figures").mkdir(parents=True)
    (mine / "figures" / "plot.png").write_bytes(b"my figure")
    (mine / "notes.txt").write_text("kept")
    code = main(["experiment", str(_toml(tmp_path)), "--out", str(mine), "--no-figures"])
    _one_line_error(capsys, code, "--out:", "figures", "--force")
    assert (mine / "figures" / "plot.png").read_bytes() == b"my figure"
    other = tmp_path / "other"  # a folder with unrelated files: used, the files kept
    other.mkdir()
    (other / "notes.txt").write_text("kept")
    ex.run_experiment(exp, other, progress=False, figures=False)
    assert (other / "notes.txt").read_text() == "kept"
    ex.run_experiment(exp, mine, progress=False, figures=False, force=True)
    assert len(load_tables(mine)["runs"]) == 1 and (mine / "notes.txt").is_file()


def _toml(tmp_path):
    p = tmp_path / "small.toml"
    p.write_text('name = "small"\nseeds = 1\n[reference]\nkind = "circle"\nmu = 0.15\n'
                 'omega = 0.2\nduration = 0.2\n[[controllers]]\nlabel = "FBC"\n'
                 'controller = "fbc"\n')
    return p


def test_run_and_experiment_take_one_lock_file(tmp_path, capsys):
    out = tmp_path / "shared"
    assert run_lock(out) == fsio.lock_path(out) == fsio.lock_path(tmp_path / "." / "shared")
    assert fsio.lock_path(out) == tmp_path / ".shared.gmpc.lock"
    exp = ex.Experiment.from_dict(_small())
    with fsio.OutputLock.of(out):  # held as `gmpc run --out shared` holds it
        with pytest.raises(fsio.LockedError, match=f"pid {os.getpid()}"):
            ex.run_experiment(exp, out, progress=False, figures=False)
        code = main(RUN + ["--out", str(out)])
        _one_line_error(capsys, code, f"pid {os.getpid()}", str(out))
    assert not (out / "runs").exists() and not (out / "steps.csv").exists()
    capsys.readouterr()
    # a real second process: an experiment holds the lock while `gmpc run` is refused
    # (the holder takes the lock file by hand, as any writer would: flock on lock_path)
    script = ("import fcntl, os, sys, time; fd = os.open(sys.argv[1], os.O_RDWR | os.O_CREAT);"
              "fcntl.flock(fd, fcntl.LOCK_EX); os.write(fd, f'pid {os.getpid()}'.encode());"
              "print('locked', flush=True); time.sleep(30)")
    holder = subprocess.Popen([sys.executable, "-c", script, str(fsio.lock_path(out))],
                              stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout is not None and holder.stdout.readline().strip() == "locked"
        code = main(RUN + ["--out", str(out)])
        _one_line_error(capsys, code, f"pid {holder.pid}")
        with pytest.raises(fsio.LockedError, match=f"pid {holder.pid}"):
            ex.run_experiment(exp, out, progress=False, figures=False)
    finally:
        holder.kill()
        holder.wait()
    assert main(RUN + ["--out", str(out)]) == 0  # the kernel dropped the lock


# ------------------------------------------------------------------ staged animations
def test_an_interrupted_animation_leaves_the_old_file(run_dir, tmp_path, monkeypatch):
    pytest.importorskip("imageio_ffmpeg")
    for name, writer in (("old.mp4", animate.FFMpegWriter), ("old.gif", StreamingGifWriter)):
        out = tmp_path / name
        out.write_bytes(b"the previous video")
        grab = writer.grab_frame
        count = {"n": 0}

        def failing(self, *a, _grab=grab, _count=count, **kw):
            _count["n"] += 1
            if _count["n"] == 3:
                raise KeyboardInterrupt  # as a Ctrl-C mid-way
            return _grab(self, *a, **kw)

        monkeypatch.setattr(writer, "grab_frame", failing)
        with pytest.raises(KeyboardInterrupt):
            animate.animate_run(run_dir, out, every=2, progress=False)
        monkeypatch.setattr(writer, "grab_frame", grab)
        assert out.read_bytes() == b"the previous video"
        assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []
        animate.animate_run(run_dir, out, every=5, progress=False)  # then replaced whole
        assert out.read_bytes() != b"the previous video" and out.stat().st_size > 1000


@pytest.mark.slow
def test_a_killed_mp4_animation_leaves_the_old_file(tmp_path):
    pytest.importorskip("imageio_ffmpeg")
    run = tmp_path / "long"
    assert main(["run", "--formulation", "fbc", "--steps", "1500", "--out", str(run)]) == 0
    out = tmp_path / "video.mp4"
    out.write_bytes(b"the previous video")
    proc = subprocess.Popen([sys.executable, "-m", "gmpc.cli", "animate", str(run), "--out",
                             str(out), "--every", "1", "--no-progress"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and proc.poll() is None:
            parts = list(tmp_path.glob(".video.mp4.tmp-*"))
            if parts and parts[0].stat().st_size > 0:
                break  # ffmpeg is writing the staged file
            time.sleep(0.05)
        assert proc.poll() is None, "the animation ended before it could be killed"
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.wait()
    assert out.read_bytes() == b"the previous video"


def test_gif_frames_are_streamed_not_held(run_dir, tmp_path, monkeypatch):
    sizes = []
    grab = StreamingGifWriter.grab_frame

    def spy(self, **kw):
        grab(self, **kw)
        sizes.append(self._fh.tell())
        assert not hasattr(self, "_frames")

    monkeypatch.setattr(StreamingGifWriter, "grab_frame", spy)
    gif = animate.animate_run(run_dir, tmp_path / "a.gif", every=2, progress=False)
    assert len(sizes) == 10 and all(b > a for a, b in zip(sizes, sizes[1:], strict=False))
    im = Image.open(gif)
    assert im.n_frames == 10 and im.info.get("loop") == 0 and im.info["duration"] == 40


def test_a_huge_run_is_capped_at_the_default_frames_with_a_hint():
    import tracemalloc

    tracemalloc.start()
    with pytest.warns(UserWarning, match=r"500000 frames .*cap of 2000.*--frames.*--every"):
        ks = animate.frame_steps(1_000_000, every=2)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert len(ks) == 2000 and ks[0] == 0 and ks[-1] == 999_999
    assert peak < 1e6  # the 500 000 steps were never materialized
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert len(animate.frame_steps(1_000_000, frames=3000)) == 3000  # asked for
        assert len(animate.frame_steps(4000, every=2)) == 2000  # at the cap: no warning


def test_the_cap_applies_end_to_end(run_dir, tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(animate, "MAX_FRAMES", 4)
    gif = tmp_path / "capped.gif"
    assert main(["animate", str(run_dir), "--out", str(gif), "--every", "1"]) == 0
    assert Image.open(gif).n_frames == 4
    assert "--frames" in capsys.readouterr().err


# ---------------------------------------------------------------------- fingerprint
def test_the_closure_is_computed_and_holds_what_the_hand_list_missed():
    closure = fingerprint.import_closure()
    for m in ("gmpc.kinds.obstacle", "gmpc.kinds.shapes", "gmpc.ocp", "gmpc.spec", "gmpc.lag",
              "gmpc.compile", "gmpc.robots", "gmpc.horizons", "analysis.schema", "analysis.runner",
              "gmpc.loop", "gmpc.backends.casadi_backend", "problems.gmpc", "dm_tasks.plant"):
        assert m in closure, m
    assert all(m.split(".")[0] in fingerprint.PACKAGES for m in closure)


def test_the_import_scan_finds_what_ast_finds_in_every_module():
    import ast

    for name, path in fingerprint.import_closure().items():
        src = path.read_bytes()
        pkg = path.name == "__init__.py"
        full = set()
        for node in ast.walk(ast.parse(src)):
            if isinstance(node, ast.Import):
                full |= {a.name for a in node.names}
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    parts = name.split(".") if pkg else name.split(".")[:-1]
                    parts = parts[:len(parts) - node.level + 1]
                    mod = ".".join(parts + ([node.module] if node.module else []))
                else:
                    mod = node.module
                full |= {mod} | {f"{mod}.{a.name}" for a in node.names}
        assert full <= fingerprint.imported_modules(name, src, is_package=pkg), name


def test_a_statement_appended_to_any_module_of_the_closure_changes_the_fingerprint():
    closure = fingerprint.import_closure()
    base = fingerprint.compute_fingerprint()
    assert base == fingerprint.code_fingerprint()
    assert len(closure) > 40
    for name, path in closure.items():
        def read(p, _path=path):
            return p.read_bytes() + (b"\n_appended = 1\n" if p == _path else b"")

        changed = fingerprint.compute_fingerprint(read=read)
        assert changed["sources"] != base["sources"], name
        assert changed["dependencies"] == base["dependencies"]


def test_a_new_import_widens_the_closure():
    runner = fingerprint.import_closure()["analysis.runner"]

    def read(p):
        extra = b"\n\ndef _f():\n    from gmpc import reference_files\n" if p == runner else b""
        return p.read_bytes() + extra

    assert "gmpc.reference_files" in fingerprint.import_closure(read=read)


def test_dependency_versions_are_in_the_fingerprint(monkeypatch):
    _, external, _ = fingerprint._walk(fingerprint.RUN_ROOTS, fingerprint.SOURCE_ROOT,
                                       fingerprint._read)
    versions = fingerprint.dependency_versions(external)
    for dist in ("numpy", "casadi", "cvxpy", "clarabel", "osqp", "scs", "scipy", "pandas"):
        assert dist in versions, dist
    assert "python" in versions
    base = fingerprint.compute_fingerprint()
    real = fingerprint._version
    monkeypatch.setattr(fingerprint, "_version",
                        lambda d: "99.0" if d.lower() == "osqp" else real(d))
    fingerprint._dependency_digest.cache_clear()
    try:
        assert fingerprint.compute_fingerprint()["dependencies"] != base["dependencies"]
    finally:
        monkeypatch.undo()
        fingerprint._dependency_digest.cache_clear()


@pytest.fixture
def fresh_fingerprint():
    fingerprint.code_fingerprint.cache_clear()
    yield
    fingerprint.code_fingerprint.cache_clear()


def test_a_keep_out_change_in_constraints_makes_resume_rerun(tmp_path, monkeypatch,
                                                              fresh_fingerprint):
    d = _small(controllers=[{"label": "GMPC", "controller": "gmpc", "horizon": 5}])
    d["plant"] = {"kinematic": {"obstacles": [{"kind": "obstacle", "centre": [0.5, 0.5],
                                               "radius": 0.05}]}}
    exp = ex.Experiment.from_dict(d)
    first = ex.run_experiment(exp, tmp_path, progress=False, figures=False)
    again = ex.run_experiment(exp, tmp_path, progress=False, figures=False)
    assert (first.executed, again.executed, again.reused) == (1, 0, 1)
    task_json = next((tmp_path / "runs").glob("*/task.json"))
    before = json.loads(task_json.read_text())["code"]
    target = fingerprint.import_closure()["gmpc.kinds.obstacle"]  # the keep-out kind
    real = fingerprint._read
    monkeypatch.setattr(fingerprint, "_read", lambda p: real(p) + (
        b"\nDEFAULT_MARGIN = 0.05  # a keep-out widened by 5 cm\n" if p == target else b""))
    fingerprint.code_fingerprint.cache_clear()
    changed = ex.run_experiment(exp, tmp_path, progress=False, figures=False)
    assert (changed.executed, changed.reused) == (1, 0)
    after = json.loads(task_json.read_text())["code"]
    assert after == fingerprint.code_fingerprint()
    assert after["sources"] != before["sources"]
    assert after["dependencies"] == before["dependencies"]


# ------------------------------------------------------------- readers racing writers
def _record(run_dir, label, steps):
    rec = RunRecord.load(run_dir)
    import dataclasses

    n = steps
    cut = {f.name: getattr(rec, f.name)[:n] for f in dataclasses.fields(rec)
           if isinstance(getattr(rec, f.name), np.ndarray)}
    return dataclasses.replace(rec, **cut, meta={**rec.meta, "label": label, "n": n})


def _race(write, is_mixed, writes: int = 120):
    """``write(i)`` up to ``writes`` times in a thread while ``is_mixed()`` reads; counts."""
    stop = threading.Event()
    done = {"n": 0}

    def writer():
        while not stop.is_set() and done["n"] < writes:
            write(done["n"])
            done["n"] += 1

    th = threading.Thread(target=writer)
    th.start()
    reads = mixed = 0
    t_end = time.monotonic() + 60
    try:
        while th.is_alive() and time.monotonic() < t_end:
            mixed += bool(is_mixed())
            reads += 1
    finally:
        stop.set()
        th.join()
    return reads, done["n"], mixed


def test_load_racing_saves_never_returns_a_mix(tmp_path, run_dir):
    a, b = _record(run_dir, "A", 7), _record(run_dir, "B", 13)
    folder = tmp_path / "r"
    a.save(folder)

    def is_mixed():
        rec = RunRecord.load(folder)
        return rec.steps != rec.meta["n"]

    reads, saves, mixed = _race(lambda i: (b if i % 2 else a).save(folder), is_mixed)
    assert reads >= 20 and saves >= 20
    assert mixed == 0


def _tables(gen, n):
    runs = pd.DataFrame({"gen": [gen] * n, "run_id": [f"r{i}" for i in range(n)]})
    steps = pd.DataFrame({"gen": [gen] * (3 * n), "k": np.arange(3 * n)})
    return {"runs.parquet": lambda p: runs.to_parquet(p),
            "steps.parquet": lambda p: steps.to_parquet(p),
            "summary.csv": pd.DataFrame({"gen": [gen]}).to_csv(index=False)}


def test_load_tables_racing_republishes_never_returns_a_mix(tmp_path):
    pytest.importorskip("pyarrow")
    fsio.publish_files(tmp_path, _tables(0, 2))

    def is_mixed():
        t = load_tables(tmp_path)
        gens = {int(t["summary"]["gen"].iloc[0]), *t["runs"]["gen"], *t["steps"]["gen"]}
        return len(gens) != 1 or len(t["runs"]) != 2 + gens.pop()

    reads, pubs, mixed = _race(
        lambda i: fsio.publish_files(tmp_path, _tables(i % 2, 2 + i % 2)), is_mixed)
    assert reads >= 20 and pubs >= 20
    assert mixed == 0


def test_a_folder_that_keeps_changing_is_one_clear_error(tmp_path, run_dir, monkeypatch):
    folder = tmp_path / "r"
    RunRecord.load(run_dir).save(folder)
    real = fsio._read_bytes
    calls = {"n": 0}

    def changing(path):  # a writer replacing the folder between every two reads
        calls["n"] += 1
        data = real(path)
        if path.name == fsio.MANIFEST and data is not None:
            return data.replace(b'"token": "', f'"token": "{calls["n"]}'.encode())
        return b"other bytes" if path.name == "steps.csv" else data

    monkeypatch.setattr(fsio, "_read_bytes", changing)
    with pytest.raises(fsio.TornFolderError, match=r"kept changing while it was read \(5 "):
        fsio.read_verified(folder, attempts=5)
    monkeypatch.setattr(fsio, "_read_bytes", lambda p: b"other bytes" if p.name == "steps.csv"
                        else real(p))
    with pytest.raises(fsio.TornFolderError, match="steps.csv differs"):  # torn: at once
        fsio.read_verified(folder, attempts=5)


# ----------------------------------------------------- foreign or torn folders, drawing
def _foreign(tmp_path, name, files):
    folder = tmp_path / name
    fsio.write_folder(folder, files)  # a valid manifest over foreign content
    return folder


@pytest.mark.parametrize("files, needles", [
    ({"steps.csv": "", "meta.json": "{}"}, ["steps.csv", "has no columns"]),
    ({"steps.csv": "a,b\n1,2\n", "meta.json": "{}"}, ["steps.csv", "lacks the column(s) t, x"]),
    ({"steps.csv": "STEPS", "meta.json": "[1, 2]"}, ["meta.json", "holds a JSON list"]),
    ({"steps.csv": "STEPS", "meta.json": "{not json"}, ["meta.json", "is not JSON"]),
    ({"steps.csv": "STEPS_TEXT_T", "meta.json": "{}"}, ["steps.csv", "'t' is not numeric"]),
])
@pytest.mark.parametrize("command", ["plot", "animate"])
def test_foreign_run_folders_are_one_clear_error(tmp_path, run_dir, capsys, files, needles,
                                                 command):
    steps = (run_dir / "steps.csv").read_text()
    files = {k: steps if v == "STEPS" else steps.replace("\n0,0,", "\n0,x,", 1)
             if v == "STEPS_TEXT_T" else v for k, v in files.items()}
    folder = _foreign(tmp_path, "foreign", files)
    out = tmp_path / ("figs" if command == "plot" else "a.gif")
    code = main([command, str(folder), "--out", str(out)])
    _one_line_error(capsys, code, *needles)


@pytest.mark.parametrize("command", ["plot", "animate"])
def test_a_folder_without_manifest_is_one_clear_error(tmp_path, run_dir, capsys, command):
    folder = tmp_path / "copied"
    folder.mkdir()
    for name in ("steps.csv", "meta.json"):
        (folder / name).write_bytes((run_dir / name).read_bytes())
    out = tmp_path / ("figs" if command == "plot" else "a.gif")
    code = main([command, str(folder), "--out", str(out)])
    _one_line_error(capsys, code, "has no manifest.json")


def test_plot_refuses_the_same_run_twice(tmp_path, run_dir, exp_dir, capsys):
    figs = str(tmp_path / "figs")
    for pair in ((run_dir, run_dir), (run_dir, f"{run_dir}/"),
                 (run_dir, run_dir.parent / "." / run_dir.name),
                 (exp_dir, next((exp_dir / "runs").iterdir()))):
        code = main(["plot", str(pair[0]), str(pair[1]), "--out", figs])
        _one_line_error(capsys, code, "RUN_DIR:", "same run folder", "give each run once")
    assert not Path(figs).exists()


def _nan_run(run_dir, tmp_path, name, k=5):
    rec = RunRecord.load(run_dir)
    pose = rec.pose.copy()
    pose[k:, 0] = np.nan
    import dataclasses

    return dataclasses.replace(rec, pose=pose).save(tmp_path / name)


@pytest.mark.parametrize("command", ["plot", "animate"])
def test_nan_poses_are_one_clear_error(tmp_path, run_dir, capsys, command):
    folder = _nan_run(run_dir, tmp_path, "nan")
    out = tmp_path / ("figs" if command == "plot" else "a.gif")
    code = main([command, str(folder), "--out", str(out)])
    _one_line_error(capsys, code, "pose (x, y) is not finite at step 5 (15 of 20 steps)")
    assert not out.exists()


def test_a_label_with_a_nul_is_one_clear_error(tmp_path, run_dir, capsys):
    rec = RunRecord.load(run_dir)
    import dataclasses

    exp = tmp_path / "exp"
    dataclasses.replace(rec, meta={**rec.meta, "label": "GM\x00PC"}).save(exp / "runs" / "r1")
    code = main(["plot", str(exp), "--out", str(tmp_path / "figs")])
    _one_line_error(capsys, code, "NUL character")
    with pytest.raises(ValidationError, match="--title: holds a NUL"):
        run_figures([run_dir], tmp_path / "figs", title="a\x00b")
