"""Navigation: maze geometry and parsing, the repertoire GP, the MCTS planner, RTE trials."""

from __future__ import annotations

import math

from dataclasses import replace

import numpy as np
import pytest
from numba import njit

from daqd.navigation.gp import DEFAULT_LENGTH_SCALE, RepertoireGP, outcome_to_prior
from daqd.navigation.maze import MazeError, load_maze, parse_maze, segment_hits, segment_hits_grid
from daqd.navigation import mt
from daqd.navigation.mcts import MCTSConfig, Planner
from daqd.navigation.pose import compose as pose_compose
from daqd.navigation.rte import NavigationConfig, navigate, parse_damage, relative_outcome, run_trial

# -- helpers ---------------------------------------------------------------------------


def straight_repertoire(n_dirs=16, lengths=(0.3, 0.6)):
    """Straight-line skills in n_dirs directions: (genotypes, descriptors, outcome)."""
    ang = np.repeat(np.linspace(-np.pi, np.pi, n_dirs, endpoint=False), len(lengths))
    r = np.tile(lengths, n_dirs)
    outcome = np.stack([r * np.cos(ang), r * np.sin(ang), np.zeros_like(r)], 1)
    genotypes = np.zeros((len(r), 36))
    genotypes[:, 0] = np.arange(len(r))  # the fake sim looks the skill up by this gene
    return genotypes, (outcome[:, :2] + 1.5) / 3.0, outcome


def compose(pose, outcome):
    return pose_compose(*pose, *outcome)


class KinematicSim:
    """HexapodSim's navigation interface on pure kinematics: skill i moves by
    ``truth[i]`` (optionally rotated by ``bias`` rad, a stand-in for damage)."""

    def __init__(self, truth, obstacles, bias=0.0, body_radius=0.2):
        self.truth, self.obstacles, self.bias, self.body_radius = truth, np.asarray(obstacles), bias, body_radius
        self._pose = (0.0, 0.0, 0.0)
        self.closed = False

    def place(self, x, y, yaw):
        self._pose = (x, y, yaw)

    def pose(self):
        return self._pose

    def measured_pose(self):
        return self._pose

    def run_skill(self, params, zero_posture_s=1.0):
        dx, dy, dth = self.truth[int(params[0])]
        c, s = math.cos(self.bias), math.sin(self.bias)
        x0, y0, _ = self._pose
        self._pose = compose(self._pose, (c * dx - s * dy, s * dx + c * dy, dth))
        far = np.array([-1e9, 1e9, -1e9, 1e9])  # contacts with obstacles only, like the simulator
        hit = segment_hits(x0, y0, self._pose[0], self._pose[1], self.body_radius, self.obstacles, far)
        return type("SkillResult", (), {"collided": bool(hit)})()

    def close(self):
        self.closed = True


# -- maze --------------------------------------------------------------------------------

TINY = """\
cell: 0.5
heading: 90
*****
*S G*
*****
"""


def test_parse_coordinates_and_heading():
    m = parse_maze(TINY)
    assert m.shape == (5, 3)
    assert m.bounds == (0.0, 2.5, 0.0, 1.5)
    assert m.start == pytest.approx((0.75, 0.75, math.pi / 2))
    assert m.goal == pytest.approx((1.75, 0.75))
    assert len(m.obstacles) == 12
    assert np.all(m.obstacles[:, 2] == 0.25)
    # the top row of the text is the top of the map (largest y)
    assert parse_maze("***\n*>*\n* *\n*G*\n***").start[1] > parse_maze("***\n*>*\n* *\n*G*\n***").goal[1]
    assert parse_maze("*****\n*< G*\n*****").start[2] == pytest.approx(math.pi)


def test_shipped_maps():
    d = load_maze("default")
    assert d.collides_segment(*d.start[:2], *d.goal) is True  # the wall blocks the straight line
    assert 4.5 < d.distance_to_goal(*d.start[:2]) < 8.0  # about ten 0.5-1 m skills
    path = d.waypoints(*d.start[:2])
    assert np.allclose(path[-1], d.goal)
    assert not any(d.collides_segment(*a, *b, radius=1.5 * d.robot_radius) for a, b in zip(path[:-1], path[1:]))
    o = load_maze("open")
    assert o.distance_to_goal(*o.start[:2]) == pytest.approx(2.0)


@pytest.mark.parametrize(
    "text, message",
    [
        ("*****\n*S X*\n*****", "unknown map character 'X'"),
        ("*****\n*S G*\n*S  *\n*****", "exactly one start"),
        ("*****\n*S  *\n*****", "exactly one goal"),
        ("colour: red\n*****\n*S G*\n*****", "unknown header key 'colour'"),
        ("cell: big\n*****\n*S G*\n*****", "must be a number"),
        ("*******\n*S * G*\n*******", "cannot be reached"),
        ("***\n\n", "exactly one start"),
        ("", "no grid lines"),
    ],
)
def test_bad_maps(text, message):
    with pytest.raises(MazeError, match=message):
        parse_maze(text, name="bad")


def test_heuristic_waypoint_follows_the_path():
    from daqd.navigation.maze import heuristic_target

    m = load_maze("default")
    a = m.arrays()

    def target(x, y):
        return heuristic_target(x, y, a.goal, a.cell, a.dist, a.next_cell, a.obstacles, a.obstacle_id, a.max_obstacle_radius, a.bounds, a.robot_radius)

    x, y = m.start[:2]
    path = m.waypoints(x, y)
    tx, ty, ok = target(x, y)
    # at a cell centre path[1] is one cell away, so RTE's rule skips to path[2] when the move is free
    assert ok and (np.allclose((tx, ty), path[2]) or np.allclose((tx, ty), path[1]))
    assert target(m.goal[0] + 0.3, m.goal[1])[:2] == pytest.approx(m.goal)  # within a cell: the goal itself
    assert not target(-5.0, -5.0)[2]


def test_bad_map_location_and_unknown_name(tmp_path):
    with pytest.raises(MazeError, match=r"bad:3:3"):
        parse_maze("; c\n*****\n*S?G*\n*****", name="bad")
    with pytest.raises(MazeError, match="shipped maps"):
        load_maze("no-such-map")
    f = tmp_path / "m.txt"
    f.write_text(TINY)
    assert load_maze(f).name == "m"


def test_collision_geometry():
    # one obstacle at (1.25, 1.75), r 0.25; robot r 0.125; no walls; map 2.5 m x 2.5 m
    m = parse_maze(".....\n..*..\n.S..G\n.....\n.....")
    ox, oy = 1.25, 1.75
    assert any(np.allclose(o[:2], (ox, oy)) for o in m.obstacles)
    assert m.collides_point(ox, oy)  # inside
    assert not m.collides_point(ox, oy - 0.5)  # well outside
    assert m.collides_point(ox + 0.375, oy)  # grazing at exactly r_obs + r_robot counts
    assert not m.collides_point(ox + 0.375 + 1e-9, oy)
    assert m.collides_segment(ox - 1.0, oy, ox + 1.0, oy)  # crosses the obstacle
    assert m.collides_segment(ox - 1.0, oy + 0.375, ox + 1.0, oy + 0.375)  # grazes it
    assert not m.collides_segment(ox - 1.0, oy + 0.376, ox + 1.0, oy + 0.376)
    assert m.collides_point(0.1, 1.0)  # the disc pokes out of the map
    assert m.collides_point(-1.0, 1.0)  # off the map
    assert not m.collides_segment(0.5, 0.5, 0.5, 2.3)
    assert m.collides_segment(0.5, 0.5, 0.5, 2.375)  # ends touching the boundary (y max 2.5)
    assert not m.collides_point(0.125 + 1e-9, 0.75)


def test_grid_collision_matches_brute_force():
    m = load_maze("default")
    a = m.arrays()
    rng = np.random.default_rng(0)
    pts = rng.uniform([-0.5, -0.5], [7.5, 5.0], size=(3000, 2))
    moves = rng.normal(0, 0.8, size=(3000, 2))
    for (x, y), (dx, dy) in zip(pts, moves):
        for r in (0.125, 0.1875):
            brute = segment_hits(x, y, x + dx, y + dy, r, a.obstacles, a.bounds)
            grid = segment_hits_grid(x, y, x + dx, y + dy, r, a.obstacles, a.obstacle_id, a.cell, a.max_obstacle_radius, a.bounds)
            assert brute == grid


# -- GP ------------------------------------------------------------------------------------


def test_gp_matches_dense_exact_gp():
    rng = np.random.default_rng(1)
    m, n = 300, 40
    desc = rng.uniform(size=(m, 2))
    prior = rng.normal(size=(m, 4))
    gp = RepertoireGP(desc, prior, signal_var=0.5, length_scale=0.1, noise_var=0.01)
    assert np.allclose(gp.mean, prior) and np.allclose(gp.var, 0.5)
    idx = rng.integers(0, m, n)
    idx[5] = idx[3]  # a skill observed twice
    y = rng.normal(size=(n, 4))
    for i, yi in zip(idx, y):
        gp.observe(i, yi)
    sq = ((desc[:, None] - desc[None]) ** 2).sum(-1)
    k = 0.5 * np.exp(-sq / (2 * 0.1**2))
    kxx = k[np.ix_(idx, idx)] + 0.01 * np.eye(n)
    ks = k[:, idx]
    mean = prior + ks @ np.linalg.solve(kxx, y - prior[idx])
    var = np.maximum(0.5 - np.einsum("ij,ji->i", ks, np.linalg.solve(kxx, ks.T)), 0)
    np.testing.assert_allclose(gp.mean, mean, atol=1e-9)
    np.testing.assert_allclose(gp.var, var, atol=1e-9)
    assert gp.n_observations == n


def test_gp_matches_scikit_learn():
    """The same posterior from scikit-learn's GaussianProcessRegressor (fixed kernel,
    no optimiser, alpha = noise), fitted on the observations minus the prior mean."""
    pytest.importorskip("sklearn")
    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.gaussian_process.kernels import RBF, ConstantKernel

    rng = np.random.default_rng(4)
    m, n = 200, 25
    desc = rng.uniform(size=(m, 2))
    prior = rng.normal(size=(m, 4))
    gp = RepertoireGP(desc, prior, signal_var=0.5, length_scale=0.04, noise_var=0.01)
    idx = rng.integers(0, m, n)
    y = prior[idx] + rng.normal(scale=0.3, size=(n, 4))
    for i, yi in zip(idx, y):
        gp.observe(i, yi)
    kernel = ConstantKernel(0.5, "fixed") * RBF(0.04, "fixed")
    ref = GaussianProcessRegressor(kernel, alpha=0.01, optimizer=None, normalize_y=False)
    ref.fit(desc[idx], y - prior[idx])
    mean, std = ref.predict(desc, return_std=True)
    np.testing.assert_allclose(gp.mean, prior + mean, atol=1e-8)
    # one variance per skill, shared by the four outputs (sklearn repeats it per target)
    np.testing.assert_allclose(gp.var, std[:, 0] ** 2, atol=1e-8)


def test_gp_length_scale_and_prior():
    assert DEFAULT_LENGTH_SCALE == pytest.approx(0.04)  # 0.12 m over our 3 m descriptor range
    p = outcome_to_prior(np.array([[0.1, -0.2, math.pi / 2]]))
    np.testing.assert_allclose(p, [[0.1, -0.2, 0.0, 1.0]], atol=1e-12)
    with pytest.raises(ValueError):
        RepertoireGP(np.zeros((3, 2)), np.zeros((3, 3)))


def test_relative_outcome():
    before, outcome = (1.0, 2.0, 0.7), (0.3, -0.1, 0.4)
    after = compose(before, outcome)
    np.testing.assert_allclose(relative_outcome(before, after), [0.3, -0.1, math.cos(0.4), math.sin(0.4)], atol=1e-12)


# -- MCTS ------------------------------------------------------------------------------------

SMALL = MCTSConfig(iterations=1000, trees=2)


def test_mcts_perfect_model_reaches_goal_in_open_map():
    maze = load_maze("open")
    _, _, outcome = straight_repertoire()
    prior = outcome_to_prior(outcome)
    planner = Planner(maze, SMALL)
    pose = maze.start
    for step in range(8):
        plan = planner.plan(pose, prior, np.zeros(len(prior)), seed=step)
        pose = compose(pose, outcome[plan.action])
        assert not maze.collides_point(*pose[:2])
        if maze.at_goal(*pose[:2]):
            break
    assert maze.at_goal(*pose[:2])
    assert step + 1 <= 6  # 2 m with 0.6 m skills: 4 is optimal


def test_mcts_deterministic_and_avoids_walls():
    maze = load_maze("default")
    _, _, outcome = straight_repertoire()
    prior = outcome_to_prior(outcome)
    planner = Planner(maze, SMALL)
    var = np.full(len(prior), 0.5)
    a = planner.plan(maze.start, prior, var, seed=3)
    b = planner.plan(maze.start, prior, var, seed=3)
    assert a.action == b.action and np.array_equal(a.skills, b.skills) and np.allclose(a.values, b.values)
    # next to a wall with a perfect model, the chosen skill must not hit it
    pose = (maze.start[0] - 0.4, maze.start[1], 0.0)  # 0.6 m from the west wall's centres
    plan = planner.plan(pose, prior, np.zeros(len(prior)), seed=0)
    end = compose(pose, outcome[plan.action])
    assert not maze.collides_segment(*pose[:2], *end[:2])


def test_pose_composition():
    rng = np.random.default_rng(0)
    for x, y, th, dx, dy, dth in rng.uniform(-4, 4, (200, 6)):
        c, s = math.cos(th), math.sin(th)
        x1, y1, th1 = pose_compose(x, y, th, dx, dy, dth)
        np.testing.assert_allclose([x1, y1], [x + c * dx - s * dy, y + s * dx + c * dy], atol=1e-12)
        assert -math.pi <= th1 < math.pi and math.isclose(math.cos(th1), math.cos(th + dth), abs_tol=1e-12)
        assert math.isclose(math.sin(th1), math.sin(th + dth), abs_tol=1e-12)


@njit
def _numba_global_draws(seed, ops, sizes):
    np.random.seed(seed)
    out = np.empty(len(ops))
    for k in range(len(ops)):
        out[k] = np.random.random() if ops[k] == 0 else np.random.normal() if ops[k] == 1 else np.random.randint(0, sizes[k])
    return out


@njit
def _own_draws(seed, ops, sizes):
    state = mt.new_state(seed)
    out = np.empty(len(ops))
    for k in range(len(ops)):
        out[k] = mt.random(state) if ops[k] == 0 else mt.normal(state) if ops[k] == 1 else mt.randint(state, sizes[k])
    return out


@pytest.mark.parametrize("seed", [0, 7, 2**32 - 1])
def test_planner_generator_draws_what_numba_global_generator_drew(seed):
    """The trials written before MCTS had its own generator are reproduced bit for bit:
    the same uniforms, normals (the kept second of a pair too) and bounded integers."""
    rng = np.random.default_rng(seed)
    ops = rng.integers(0, 3, 50_000)
    sizes = rng.choice([1, 2, 3, 1000, 1500, 2**31 + 5, 2**32 + 3, 2**40 + 7], len(ops)).astype(np.int64)
    a, b = _numba_global_draws(seed, ops, sizes), _own_draws(seed, ops, sizes)
    assert np.array_equal(a, b) and np.array_equal(np.signbit(a), np.signbit(b))


@njit
def _numba_global_next(seed):
    if seed >= 0:
        np.random.seed(seed)
    return np.random.random()


def test_planner_leaves_numba_global_generator_alone():
    """Planning neither reseeds nor draws from the generator every numba function of
    the process shares, and one step's plan is a function of (seed, step) alone."""
    maze = load_maze("default")
    prior = outcome_to_prior(straight_repertoire()[2])
    planner = Planner(maze, SMALL)
    var = np.full(len(prior), 0.5)
    _numba_global_next(5)
    expected = _numba_global_next(-1)
    _numba_global_next(5)
    a = planner.plan(maze.start, prior, var, seed=3, step=2)
    assert _numba_global_next(-1) == expected
    b = planner.plan(maze.start, prior, var, seed=3, step=2)
    assert a.action == b.action and np.array_equal(a.values, b.values) and np.array_equal(a.child_visits, b.child_visits)
    c = planner.plan(maze.start, prior, var, seed=3, step=3)
    assert not (np.array_equal(a.skills, c.skills) and np.array_equal(a.values, c.values))


def test_mcts_config_checks():
    from daqd.config import ConfigError, from_dict

    with pytest.raises(ConfigError, match="iterations"):
        MCTSConfig(iterations=1)
    with pytest.raises(ConfigError, match="unknown config key"):
        from_dict(NavigationConfig, {"mcts": {"iteration": 5}})
    cfg = from_dict(NavigationConfig, {"damage": [4, 1], "mcts": {"trees": 1, "iterations": 50}, "world": "reality-gap"})
    assert cfg.damage == (1, 4) and cfg.mcts.trees == 1
    with pytest.raises(ConfigError, match="leg indices"):
        NavigationConfig(damage=(6,))
    # a world given past from_dict (navigate(world=...) replaces it) is checked too, before any trial
    with pytest.raises(ConfigError, match="unknown world 'mars'.*'sim', 'reality-gap'"):
        replace(cfg, world="mars")
    with pytest.raises(ConfigError, match="unknown world"):
        navigate("no-such-run.h5", out="t.h5", world="mars")
    assert parse_damage("none") == () and parse_damage("1") == (1,) and parse_damage("1,4") == (1, 4)


# -- RTE trials --------------------------------------------------------------------------------


def _fake_factory(outcome, bias=0.0, made=None):
    def make(config, obstacles, seed):
        sim = KinematicSim(outcome, obstacles, bias=bias)
        if made is not None:
            made.append(sim)
        return sim

    return make


@pytest.mark.parametrize("bias", [0.0, 0.6])
def test_trial_kinematic_reaches_goal(bias):
    """Reset-free loop end to end on kinematics; with a biased robot (skills
    rotated by 0.6 rad: a crude 'damage') the GP has to correct the repertoire."""
    genotypes, desc, outcome = straight_repertoire()
    made = []
    cfg = NavigationConfig(maze="open", max_actions=20, mcts=SMALL)
    res = run_trial((genotypes, desc, outcome), cfg, seed=0, progress=False, make_sim=_fake_factory(outcome, bias, made))
    assert made[0].closed
    assert res.success and res.termination == "goal"
    assert res.poses.shape == (res.n_actions + 1, 3) and res.skills.shape == (res.n_actions,)
    assert res.final_distance < 0.25
    # the observed outcome is the biased truth, in the frame of the pose before the action
    i = res.skills[0]
    c, s = math.cos(bias), math.sin(bias)
    dx, dy = outcome[i, :2]
    np.testing.assert_allclose(res.outcomes[0, :2], [c * dx - s * dy, s * dx + c * dy], atol=1e-12)


def test_trial_stops_on_collision():
    genotypes, desc, outcome = straight_repertoire()
    # the robot's skills go 180° the wrong way and it believes the repertoire: it walks into a wall
    cfg = NavigationConfig(maze="open", max_actions=30, mcts=MCTSConfig(iterations=50, trees=1))
    res = run_trial((genotypes, desc, outcome), cfg, seed=0, progress=False, make_sim=_fake_factory(outcome * [3, 3, 1], math.pi))
    assert not res.success and res.termination == "collision"
    assert res.contact[-1] and res.collisions == 1 and res.contacts == 1


def _straight_run_file(path, algo):
    """A run file holding :func:`straight_repertoire` as its archive."""
    from daqd import h5

    genotypes, desc, outcome = straight_repertoire()
    m = len(genotypes)
    archive = {"genotypes": genotypes, "descriptors": desc, "fitness": np.zeros(m), "outcome": outcome, "disagreement": np.zeros(m)}
    metrics = {"n_evals": np.array([100]), "size": np.array([m])}  # columns of a real run's /metrics
    h5.write_file(path, "daqd.run", {"archive": archive, "metrics": metrics}, attrs={"task": "omni", "algo": algo, "n_evals": 100}, config={}, seed=0)
    return path


def test_navigate_writes_trial_file(tmp_path, monkeypatch, caplog):
    h5 = pytest.importorskip("daqd.h5")
    from daqd import aggregate
    from daqd.navigation import rte

    caplog.set_level("INFO", logger=rte.__name__)
    run = _straight_run_file(tmp_path / "run.h5", "qd")
    monkeypatch.setattr(rte, "_default_sim", _fake_factory(straight_repertoire()[2]))
    out = tmp_path / "trial.h5"
    res = rte.navigate(str(run), config={"maze": "open", "max_actions": 20, "mcts": {"trees": 1, "iterations": 300}}, seed=1, out=out, damage="none", progress=False)
    content = h5.read_file(out, "daqd.navigation_trial")
    assert np.array_equal(content.data["skills"], res.skills)
    df = aggregate.navigation([out])
    row = df.iloc[0]
    assert row.repertoire == "qd_upper" and row.damage == "none" and row.world == "sim"
    assert bool(row.success) == res.success and row.actions == res.n_actions
    assert row.termination == res.termination and row.contacts == res.contacts and row.repertoire_size == 32
    # same inputs, same bytes
    out2 = tmp_path / "trial2.h5"
    rte.navigate(str(run), config={"maze": "open", "max_actions": 20, "mcts": {"trees": 1, "iterations": 300}}, seed=1, out=out2, damage="none", progress=False)
    assert out2.read_bytes() == out.read_bytes()
    # planning times stay out of the file but are logged, one per action
    logged = [r.getMessage() for r in caplog.records if r.getMessage().startswith("planning seconds per action:")]
    assert len(logged) == 2 and len(logged[-1].split(":")[1].split()) == res.n_actions


def test_median_trial_and_paths_figure(tmp_path, monkeypatch):
    pd = pytest.importorskip("pandas")
    from daqd import aggregate, plots
    from daqd.navigation import rte

    trials = pd.DataFrame({"seed": [0, 1, 2, 3], "actions": [30, 12, 14, 9], "success": [False, True, True, True]})
    assert plots.median_trial(trials).seed == 1  # median 13: 12 and 14 tie, lower seed wins
    assert plots.median_trial(trials[trials.seed != 3]).seed == 2  # median 14

    run = _straight_run_file(tmp_path / "run.h5", "daqd")
    monkeypatch.setattr(rte, "_default_sim", _fake_factory(straight_repertoire()[2]))
    outs = []
    for seed in (0, 1):
        outs.append(tmp_path / "results" / f"trial{seed}.h5")
        rte.navigate(str(run), config={"maze": "open", "max_actions": 20, "mcts": {"trees": 1, "iterations": 200}},
                     seed=seed, out=outs[-1], damage="none", progress=False)
    # sources relative to the workflow directory (the CSV's parent's parent), not the cwd
    monkeypatch.chdir(tmp_path)
    csv = tmp_path / "results" / "navigation.csv"
    aggregate.write_navigation([o.relative_to(tmp_path) for o in outs], csv)
    monkeypatch.chdir(tmp_path / "results")
    png = plots.navigation_paths(csv, tmp_path / "paths.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # a damage x world combination without trials leaves its panel empty, not an error
    df = pd.read_csv(csv)
    df.loc[1, ["damage", "world"]] = ["1", "reality-gap"]
    df.to_csv(csv, index=False)
    assert plots.navigation_paths(csv, tmp_path / "partial.png").exists()


@pytest.mark.slow
def test_trial_in_pybullet_intact_and_damaged():
    pytest.importorskip("pybullet")
    from daqd.hexapod.sim import HexapodSim

    rng = np.random.default_rng(0)
    genotypes = rng.uniform(size=(12, 36))
    with HexapodSim() as sim:
        finals = np.array([sim.episode(g)[0][-1] for g in genotypes])
    from scipy.spatial.transform import Rotation

    yaw = Rotation.from_rotvec(finals[:, 0:3]).as_euler("xyz")[:, 2]
    outcome = np.stack([finals[:, 3], finals[:, 4], yaw], 1)
    desc = (outcome[:, :2] + 1.5) / 3
    for damage in ((), (1,)):
        cfg = NavigationConfig(maze="open", max_actions=3, damage=damage, mcts=MCTSConfig(iterations=50, trees=1))
        res = run_trial((genotypes, desc, outcome), cfg, seed=0, progress=False)
        assert 1 <= res.n_actions <= 3
        assert res.poses.shape == (res.n_actions + 1, 3)
        assert np.allclose(res.poses[0, :2], load_maze("open").start[:2], atol=0.05)
        assert np.all(np.isfinite(res.outcomes))


def test_removing_every_leg_is_refused_by_name():
    from daqd.config import ConfigError, from_dict
    from daqd.navigation.rte import NavigationConfig

    with pytest.raises(ConfigError, match="all 6 legs"):
        from_dict(NavigationConfig, {"damage": [0, 1, 2, 3, 4, 5]})
    assert from_dict(NavigationConfig, {"damage": [0, 1, 2, 3, 4]}).damage == (0, 1, 2, 3, 4)


def test_a_navigation_job_does_not_import_torch(tmp_path):
    """A trial has no use for torch, whose import alone is seconds of each of the
    pipeline's navigation jobs: `daqd navigate` runs without importing it."""
    import subprocess
    import sys

    from daqd.experiment import write_run

    from fakes import fake_run

    fake = fake_run("qd", 120, 0)  # genotypes in [0, 1]: real controllers for the simulator
    while not fake.finished:
        fake.step()
    run = write_run(tmp_path / "run.h5", fake, {})
    script = (
        "import sys\n"
        "from daqd.cli import main\n"
        f"code = main(['navigate', '--repertoire', {str(run)!r}, '--out', {str(tmp_path / 'trial.h5')!r},"
        " '--no-progress', '--config-json', '{\"maze\": \"open\", \"max_actions\": 2,"
        " \"mcts\": {\"trees\": 1, \"iterations\": 50}}'])\n"
        "assert code in (0, None), code\n"
        "print('torch' in sys.modules)\n"
    )
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().splitlines()[-1] == "False"
    assert (tmp_path / "trial.h5").exists()
