"""`daqd render`: skills replayed in pybullet as animations, and navigation replays."""

from __future__ import annotations

import math

import numpy as np
import pytest

from daqd import h5
from daqd.cli import main
from daqd.render import RenderConfig, ReplayConfig
from daqd.render.files import read_gif, write_animation
from daqd.render.replays import _gp_predictions, navigation_frames
from daqd.render.skills import Skill, fixed_view, pick_skills, project, sheet, skill_frames
from test_navigation import _fake_factory, _straight_run_file, straight_repertoire

SMALL = RenderConfig(width=160, height=120, fps=10, count=1)


@pytest.fixture(scope="module")
def run_file(tmp_path_factory):
    """A real omni run: 40 random gaits, evaluated in pybullet."""
    from daqd.experiment import discover

    path = tmp_path_factory.mktemp("render") / "run.h5"
    discover("omni", "random", 40, 3, path, progress=False)
    return path


def farthest_skill(path):
    run = h5.read_run(path)
    return int(np.argmax(np.linalg.norm(run.outcome[:, :2], axis=1))), run


def body_centroid(frame):
    """Mean pixel (column, row) of the robot's red body."""
    r, g, b = (frame[..., k].astype(int) for k in range(3))
    rows, cols = np.nonzero((r > 120) & (r > 2 * g) & (r > 2 * b))
    assert len(rows) > 20, "the robot's body is not in the picture"
    return np.array([cols.mean(), rows.mean()])


# --- pure pieces ------------------------------------------------------------------------


def test_pick_skills_best_then_farthest_apart():
    d = np.array([[0.5, 0.5], [0.52, 0.5], [0.0, 0.0], [1.0, 1.0], [0.9, 0.95]])
    f = np.array([-1.0, -0.1, -2.0, -3.0, -0.1])
    picks = pick_skills(d, f, 3)
    assert picks[0] == 1  # best; ties go to the lowest index
    # then the farthest from it, then the farthest from both
    assert list(picks) == [1, 2, 3]
    assert list(pick_skills(d, f, 10)) == [1, 2, 3, 4, 0]
    with pytest.raises(ValueError, match="empty"):
        pick_skills(np.zeros((0, 2)), np.zeros(0), 1)


def test_projection_and_the_fixed_view_hold_the_path():
    import pybullet as p

    config = RenderConfig(width=200, height=100)
    eye, target = fixed_view((0.0, 0.0), (1.0, 0.0), config)
    view = p.computeViewMatrix(list(eye), list(target), [0, 1, 0])
    proj = p.computeProjectionMatrixFOV(50.0, 2.0, 0.02, 20.0)
    px = project(np.array([target, (0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (0.5, 0.3, 0.0)]), view, proj, 200, 100)
    np.testing.assert_allclose(px[0], [100, 50], atol=1e-6)  # the target is the image centre
    assert px[1, 0] < px[0, 0] < px[2, 0]  # world +x is image right
    assert px[3, 1] < px[0, 1]  # world +y is image up
    assert np.all((px[:, 0] > 0) & (px[:, 0] < 200) & (px[:, 1] > 0) & (px[:, 1] < 100))


def test_sheet_tiles_and_checks_shapes():
    a = np.zeros((2, 4, 6, 3), np.uint8)
    b = np.full((2, 4, 6, 3), 7, np.uint8)
    out = sheet([a, b, a])
    assert out.shape == (2, 8, 12, 3)
    assert (out[:, :4, 6:] == 7).all() and (out[:, 4:, 6:] == 255).all()  # b, then a blank cell
    with pytest.raises(ValueError, match="differ in shape"):
        sheet([a, np.zeros((3, 4, 6, 3), np.uint8)])


def test_writer_formats_and_no_partial_files(tmp_path):
    frames = np.random.default_rng(0).integers(0, 255, (3, 16, 20, 3), dtype=np.uint8)
    out = write_animation(frames, tmp_path / "a.gif", fps=10)
    back = read_gif(out)
    assert back.shape == frames.shape
    with pytest.raises(ValueError, match="unknown animation format"):
        write_animation(frames, tmp_path / "a.png", fps=10)
    with pytest.raises(ValueError, match=r"\(F, H, W, 3\) uint8"):
        write_animation(frames.astype(float), tmp_path / "b.gif", fps=10)
    try:
        import imageio_ffmpeg
    except ImportError:
        with pytest.raises(ValueError, match="imageio-ffmpeg"):
            write_animation(frames, tmp_path / "a.mp4", fps=10)
        assert sorted(p.name for p in tmp_path.iterdir()) == ["a.gif"]
        return
    # odd sizes are cut to even ones, which H.264 needs
    odd = np.random.default_rng(1).integers(0, 255, (5, 17, 21, 3), dtype=np.uint8)
    reader = imageio_ffmpeg.read_frames(str(write_animation(odd, tmp_path / "a.mp4", fps=10)))
    meta = next(reader)
    assert meta["size"] == (20, 16) and meta["fps"] == 10 and sum(1 for _ in reader) == 5
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.gif", "a.mp4"]


# --- skills in pybullet ------------------------------------------------------------------


@pytest.mark.slow
def test_rendering_does_not_change_the_skill(run_file):
    from daqd.hexapod.sim import HexapodSim

    i, run = farthest_skill(run_file)
    skill = Skill(i, run.genotypes[i], run.descriptors[i], float(run.fitness[i]), "omni", tuple(run.outcome[i, :2]))
    frames, states = skill_frames(skill, config=SMALL)
    with HexapodSim() as sim:
        plain, _ = sim.episode(run.genotypes[i])
    assert np.array_equal(states, plain)
    assert frames.shape == (31, 120, 160, 3)  # 3 s at 10 fps, and the start
    # the archive's outcome is this episode's end
    np.testing.assert_allclose(states[-1, 3:5], run.outcome[i, :2], atol=1e-9)


@pytest.mark.slow
def test_render_cli_walks_in_the_direction_of_the_descriptor(run_file, tmp_path):
    i, run = farthest_skill(run_file)
    moved = run.outcome[i, :2]
    assert np.linalg.norm(moved) > 0.1, "no random gait of this seed moves: choose another seed"
    out = tmp_path / "fixed.gif"
    assert main(["render", str(run_file), "--out", str(out), "--index", str(i), "--camera", "fixed",
                 "--size", "240x180", "--fps", "10", "--no-progress"]) == 0
    frames = read_gif(out)
    assert frames.shape[0] == 31
    shift = body_centroid(frames[-1]) - body_centroid(frames[0])
    shift[1] = -shift[1]  # image rows grow downwards, world y upwards
    cos = shift @ moved / (np.linalg.norm(shift) * np.linalg.norm(moved))
    assert cos > 0.9, f"the body moved {shift} px, the skill {moved} m"
    assert np.linalg.norm(shift) > 10
    # the follow camera keeps the robot in view while the frames change
    follow = tmp_path / "follow.gif"
    assert main(["render", str(run_file), "--out", str(follow), "--index", str(i), "--size", "160x120",
                 "--fps", "10", "--no-progress"]) == 0
    f = read_gif(follow)
    assert np.abs(f[-1].astype(int) - f[0].astype(int)).mean() > 2
    body_centroid(f[-1])
    # deterministic: the same options, the same bytes
    again = tmp_path / "again.gif"
    main(["render", str(run_file), "--out", str(again), "--index", str(i), "--camera", "fixed",
          "--size", "240x180", "--fps", "10", "--no-progress"])
    assert again.read_bytes() == out.read_bytes()


@pytest.mark.slow
def test_default_sheet_and_damage(run_file, tmp_path, capsys):
    out = tmp_path / "sheet.gif"
    assert main(["render", str(run_file), "--out", str(out), "--size", "80x64", "--fps", "5", "--no-progress"]) == 0
    run = h5.read_run(run_file)
    picked = pick_skills(run.descriptors, run.fitness, 4)
    assert f"skills {list(map(int, picked))}" in capsys.readouterr().out
    assert read_gif(out).shape == (16, 128, 160, 3)  # 2 x 2 skills
    # a removed leg: the same skill ends elsewhere, and fewer dark (leg) pixels show
    i, run = farthest_skill(run_file)
    skill = Skill(i, run.genotypes[i], run.descriptors[i], float(run.fitness[i]), "omni", tuple(run.outcome[i, :2]))
    cfg = RenderConfig(width=160, height=120, fps=10, camera="fixed")
    intact, s0 = skill_frames(skill, config=cfg, caption=False)
    damaged, s1 = skill_frames(skill, config=cfg, damage=(1,), caption=False)
    assert not np.allclose(s0[-1, 3:5], s1[-1, 3:5], atol=1e-3)

    def leg_pixels(frame):
        return int((frame.max(axis=-1) < 90).sum())

    assert leg_pixels(damaged[0]) < leg_pixels(intact[0])


def test_render_refuses_bad_requests(run_file, tmp_path, capsys):
    out = tmp_path / "x.gif"
    assert main(["render", str(run_file), "--out", str(out), "--index", "100000"]) == 2
    assert "out of range" in capsys.readouterr().err
    assert main(["render", str(run_file), "--out", str(tmp_path / "x.png")]) == 2
    assert "unknown animation format" in capsys.readouterr().err
    assert main(["render", str(run_file), "--out", str(out), "--index", "0", "--count", "2"]) == 2
    assert "not both" in capsys.readouterr().err
    assert main(["render", str(run_file), "--out", str(out), "--config-json", '{"camra": "fixed"}']) == 2
    assert "camra" in capsys.readouterr().err
    model = tmp_path / "other.h5"
    h5.write_file(model, "daqd.navigation_trial", {"poses": np.zeros((1, 3))}, attrs={}, config={}, seed=0)
    assert main(["render", str(model), "--out", str(out), "--index", "1"]) == 2
    assert "apply to run files" in capsys.readouterr().err
    assert not out.exists()


# --- navigation replay --------------------------------------------------------------------


@pytest.fixture
def trial(tmp_path, monkeypatch):
    from daqd.navigation import rte

    run = _straight_run_file(tmp_path / "repertoire.h5", "qd")
    monkeypatch.setattr(rte, "_default_sim", _fake_factory(straight_repertoire()[2], bias=0.3))
    out = tmp_path / "trial.h5"
    result = rte.navigate(str(run), config={"maze": "open", "max_actions": 20, "mcts": {"trees": 1, "iterations": 300}},
                          seed=1, out=out, progress=False)
    return out, run, result


def test_navigation_replay_draws_every_action(trial, tmp_path):
    out, run, result = trial
    frames = navigation_frames(out, run, ReplayConfig(width=300))
    assert len(frames) == result.n_actions + 1
    # the path grows: every frame differs from the one before
    assert all(np.abs(a.astype(int) - b.astype(int)).sum() > 0 for a, b in zip(frames[1:], frames[:-1]))
    gif = tmp_path / "replay.gif"
    assert main(["render", str(out), "--out", str(gif), "--repertoire", str(run)]) == 0
    assert len(read_gif(gif)) == result.n_actions + 1


def test_a_replay_takes_its_size_and_rate_from_the_config(trial, tmp_path):
    from PIL import Image

    out, run, result = trial
    default = navigation_frames(out)
    assert default.shape[2] == 480  # the replay's defaults: 480 px wide, the maze's aspect
    frames = navigation_frames(out, config=ReplayConfig(width=200, height=150))
    assert frames.shape == (result.n_actions + 1, 150, 200, 3)
    gif = tmp_path / "replay.gif"
    assert main(["render", str(out), "--out", str(gif), "--size", "240x160", "--fps", "2"]) == 0
    with Image.open(gif) as img:
        assert img.size == (240, 160) and img.info["duration"] == 500
    configured = tmp_path / "configured.gif"
    assert main(["render", str(out), "--out", str(configured),
                 "--config-json", '{"width": 100, "fps": 50, "replay": {"width": 320, "fps": 5}}']) == 0
    with Image.open(configured) as img:
        assert img.size[0] == 320 and img.info["duration"] == 200  # the skills' size and rate do not apply


def test_gp_predictions_replay_the_trial(trial):
    out, run, result = trial
    content = h5.read_file(out, "daqd.navigation_trial")
    predicted = _gp_predictions(content, h5.read_run(run))
    # before any observation the GP mean is the repertoire's prior outcome, in the robot frame
    x, y, th = result.measured_poses[0]
    dx, dy, dyaw = straight_repertoire()[2][result.skills[0]]
    np.testing.assert_allclose(predicted[0], [x + math.cos(th) * dx - math.sin(th) * dy,
                                              y + math.sin(th) * dx + math.cos(th) * dy, th + dyaw], atol=1e-9)
    # the robot is biased by 0.3 rad: the GP learns it, so later predictions err less than the prior
    prior_err = np.linalg.norm(predicted[0, :2] - result.poses[1, :2])
    later = np.linalg.norm(predicted[-3:, :2] - result.poses[-3:, :2], axis=1)
    assert later.mean() < prior_err

