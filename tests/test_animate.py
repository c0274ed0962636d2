"""``gmpc animate`` / :func:`analysis.animate.animate_run`: frames read back, horizons drawn,
formats and bad input; progress on a terminal by default."""

import importlib.util
import sys

import numpy as np
import pytest
from PIL import Image

from analysis import animate, cli
from gmpc.cli import _parser, main
from gmpc.errors import MissingExtraError, ValidationError
from gmpc.record import RunRecord

ORANGE = np.array([255, 127, 14])  # tab:orange, the predicted horizon


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("anim") / "run"
    assert main(["run", "--reference", "circle", "--steps", "60", "--x0", "-0.1,-0.1,0.3",
                 "--record-predictions", "--out", str(out)]) == 0
    return out


def frames(gif):
    im = Image.open(gif)
    out = []
    for i in range(im.n_frames):
        im.seek(i)
        out.append(np.asarray(im.convert("RGB"), dtype=int))
    return out


def orange_pixels(img) -> int:
    return int(np.sum(np.abs(img - ORANGE).max(axis=-1) < 40))


def test_gif_has_the_expected_frames_and_draws_the_horizon(run_dir, tmp_path, capsys):
    gif = tmp_path / "run.gif"
    assert main(["animate", str(run_dir), "--out", str(gif), "--every", "10"]) == 0
    assert capsys.readouterr().out.strip() == f"animation: {gif}"
    imgs = frames(gif)
    assert len(imgs) == 6  # steps 0, 10, ..., 50 of 60
    assert imgs[0].shape == (350, 350, 3)  # 3.5 in at 100 dpi
    for img in imgs:
        assert img.std() > 5
        colours, counts = np.unique((img // 32).reshape(-1, 3), axis=0, return_counts=True)
        assert np.sum(counts >= 20) >= 4
    assert not np.array_equal(imgs[0], imgs[-1])  # the robot moves
    # the predicted horizon (orange legend line plus the horizon) vs the legend alone
    gif2 = tmp_path / "none.gif"
    assert main(["animate", str(run_dir), "--out", str(gif2), "--every", "10",
                 "--no-predictions"]) == 0
    without = frames(gif2)
    assert len(without) == 6
    assert all(orange_pixels(a) > orange_pixels(b) + 5 for a, b in zip(imgs, without,
                                                                       strict=True))


def test_frames_option_spreads_frames_over_the_run(run_dir, tmp_path):
    gif = animate.animate_run(run_dir, tmp_path / "a.gif", frames=4, dpi=50)
    assert Image.open(gif).n_frames == 4
    np.testing.assert_array_equal(animate.frame_steps(60, frames=4), [0, 20, 39, 59])
    np.testing.assert_array_equal(animate.frame_steps(60, every=25), [0, 25, 50])
    # default: real time, one frame per 1 / (fps dt) steps
    np.testing.assert_array_equal(animate.frame_steps(7, dt=0.02, fps=25), [0, 2, 4, 6])
    np.testing.assert_array_equal(animate.frame_steps(3, dt=0.1, fps=25), [0, 1, 2])


def test_a_run_without_predictions_animates_without_a_horizon(run_dir, tmp_path):
    rec = RunRecord.load(run_dir)
    rec.predictions = None
    gif = animate.animate_run(rec, tmp_path / "plain.gif", frames=3, dpi=50)
    assert Image.open(gif).n_frames == 3


def test_mp4_through_imageio_ffmpeg(run_dir, tmp_path):
    if importlib.util.find_spec("imageio_ffmpeg") is None:
        with pytest.raises(MissingExtraError, match="imageio_ffmpeg"):
            animate.animate_run(run_dir, tmp_path / "a.mp4", frames=3)
        assert not (tmp_path / "a.mp4").exists()
        return
    import imageio_ffmpeg

    mp4 = animate.animate_run(run_dir, tmp_path / "a.mp4", frames=5, fps=10)
    n, secs = imageio_ffmpeg.count_frames_and_secs(str(mp4))
    assert n == 5 and secs == pytest.approx(0.5, abs=0.11)


def test_mp4_without_imageio_ffmpeg_is_one_clear_error(run_dir, tmp_path, monkeypatch,
                                                       capsys):
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name == "imageio_ffmpeg" else real(name, *a))
    assert main(["animate", str(run_dir), "--out", str(tmp_path / "a.mp4")]) == 2
    err = capsys.readouterr().err.strip()
    assert err == ("gmpc: error: MP4 output: needs the 'video' extra (imageio_ffmpeg is not "
                   "installed): pip install 'gmpc[video]'")
    assert not (tmp_path / "a.mp4").exists()


def test_bad_input_is_refused_before_any_drawing(run_dir, tmp_path, capsys):
    assert main(["animate", str(run_dir), "--out", str(tmp_path / "a.avi")]) == 2
    assert "--out: unknown format '.avi'; valid: .gif, .mp4" in capsys.readouterr().err
    for opt in ("--fps", "--every", "--frames"):
        with pytest.raises(SystemExit) as exc:
            main(["animate", str(run_dir), "--out", str(tmp_path / "a.gif"), opt, "0"])
        assert exc.value.code == 2
        assert f"argument {opt}: must be > 0, got 0" in capsys.readouterr().err
    with pytest.raises(ValidationError, match="every"):
        animate.animate_run(run_dir, tmp_path / "a.gif", every=0)
    with pytest.raises(ValidationError, match="not a run folder|holds no run"):
        animate.animate_run(tmp_path, tmp_path / "a.gif")
    assert not (tmp_path / "a.gif").exists()


def test_progress_by_default_on_a_terminal(run_dir, tmp_path, monkeypatch, capsys):
    p = _parser()
    for argv in (["experiment", "fig5", "--out", "x"], ["sweep", "fig5", "--out", "x"],
                 ["animate", "r", "--out", "x.gif"]):
        args = p.parse_args(argv)
        monkeypatch.setattr(sys.stdout, "isatty", lambda: True)
        assert cli._progress(args) is True
        monkeypatch.setattr(sys.stdout, "isatty", lambda: False)
        assert cli._progress(args) is False
        assert cli._progress(p.parse_args([*argv, "--progress"])) is True
        assert cli._progress(p.parse_args([*argv, "--no-progress"])) is False
    # a bar on stderr with --progress, none without a terminal
    animate.animate_run(run_dir, tmp_path / "p.gif", frames=2, dpi=40, progress=True)
    assert "frame" in capsys.readouterr().err
    animate.animate_run(run_dir, tmp_path / "q.gif", frames=2, dpi=40)
    assert capsys.readouterr().err == ""
