"""``daqd model-check``: a dynamics model on offspring it did not choose."""

import numpy as np
import pandas as pd
import pytest

from daqd.algorithms import sections_of, typed_sections
from daqd.experiment import build_run, resolved_config, write_model, write_run
from daqd.hexapod.controller import targets_batch
from daqd.model_check import COLUMNS, ModelCheckConfig, check_direct, check_model, model_check
from daqd.tasks import get_task
from daqd.trajectory import POS, ROTVEC, Trajectory

from fakes import fake_states

pytestmark = pytest.mark.usefixtures("one_torch_thread")
OMNI = get_task("omni")
TINY = {"ensemble": {"hidden": [8, 8]}, "training": {"max_steps": 20}, "invariant": {"max_steps": 20},
        "direct": {"hidden": 8, "max_steps": 50, "train_every_evals": 100},
        "discovery": {"max_imagined_generations": 2, "batch_size": 50, "min_imagined_additions": 10}}


def robot(params):
    return Trajectory(fake_states(params), targets_batch(params))


def tiny_run(tmp_path, algo, snapshots=(150,)):
    typed = typed_sections(algo, OMNI, {k: v for k, v in TINY.items() if k in sections_of(algo)})
    run = build_run(algo, "omni", typed, evaluate=robot, start_state=np.zeros(48), seed=0, budget=300,
                    snapshot_at=snapshots, snapshot_models=True)
    while not run.finished:
        run.step()
    config = resolved_config("omni", algo, 300, 0, snapshots, typed)
    out = tmp_path / algo
    out.mkdir()
    write_run(out / "run.h5", run, config)
    write_model(out / "model.h5", run.surrogate, config, 0, run.model_snapshots)
    return out / "run.h5", out / "model.h5", run


@pytest.mark.slow
@pytest.mark.parametrize("algo", ["daqd", "daqd-inv"])
def test_model_check_rows_per_model_and_equivariance(tmp_path, algo):
    run_path, model_path, run = tiny_run(tmp_path, algo)
    out = model_check(model_path, run_path, tmp_path / "check.csv", cfg=ModelCheckConfig(offspring=12))
    table = pd.read_csv(out)
    assert list(table.columns) == list(COLUMNS)
    assert list(table.n_evals) == [150, 300] and set(table.algorithm) == {algo} and (table.offspring == 12).all()
    assert np.isfinite(table.error_median_l).all() and (table.error_median_l >= 0).all()
    if algo == "daqd-inv":  # the heading-frame model is equivariant by construction
        assert (table.shift_violation_median_l < 1e-3).all() and (table.turn_violation_median_l < 1e-3).all()
    else:
        assert (table.shift_violation_median_l > 1e-3).any()


def test_check_model_measures_known_errors():
    """A model whose rollouts end at twice the real displacement: slope 2, and an error
    of the real displacement in descriptor units."""

    class Doubling:
        class config:
            disagreement = "position"
            state = "heading"

    real = fake_states(np.random.default_rng(0).random((20, 36)))

    def fake_imagine(model, genotypes, start):
        s = np.broadcast_to(real, (2, *real.shape)).copy()
        s[..., POS.start:POS.start + 2] *= 2
        s[..., POS.start:POS.start + 2] += start[POS.start:POS.start + 2]  # equivariant to a shift
        return Trajectory(s, np.zeros((2, 20, 300, 18)))

    import daqd.models.imagination as imagination

    keep = imagination.imagine
    imagination.imagine = fake_imagine
    try:
        row = check_model(Doubling(), np.zeros(48), np.zeros((20, 36)), real, OMNI, 0.015, "member0")
    finally:
        imagination.imagine = keep
    d = real[:, -1, POS][:, :2]
    assert row["slope"] == pytest.approx(2.0)
    assert row["error_median_l"] == pytest.approx(np.median(np.linalg.norm(d, axis=1)) / 3.0 / 0.015)
    assert row["shift_violation_median_l"] == pytest.approx(0.0, abs=1e-9)
    assert row["turn_violation_median_l"] > 0  # its displacement does not turn with the start


@pytest.mark.slow
def test_model_check_of_m_qd_s_direct_model(tmp_path):
    """M-QD writes its direct model (genotype -> descriptor) with --model-out; the check
    gives the error and the slope at each snapshot, and leaves what needs members, a
    start state or a rollout empty."""
    from daqd import h5

    run_path, model_path, run = tiny_run(tmp_path, "mqd")
    content = h5.read_file(model_path)
    assert content.format == "daqd.direct_model" and sorted(content.data["snapshots"]) == ["eval_150"]
    table = pd.read_csv(model_check(model_path, run_path, tmp_path / "check.csv", cfg=ModelCheckConfig(offspring=12)))
    assert list(table.columns) == list(COLUMNS) and list(table.n_evals) == [150, 300]
    assert np.isfinite(table.error_median_l).all() and np.isfinite(table.slope).all()
    empty = ["error_member0_median_l", "error_mean_median_l", "disagreement_spearman", "shift_violation_median_l",
             "turn_violation_median_l", "imagined_wrap_fraction"]
    assert table[empty].isna().all().all()
    # the snapshot is the model as it stood at 150 evaluations, not the final one
    assert table.error_median_l.iloc[0] != table.error_median_l.iloc[1]


def test_check_direct_measures_known_errors():
    """A direct model that predicts twice the real displacement: slope 2, and an error of
    the real displacement in descriptor units."""
    real = fake_states(np.random.default_rng(0).random((20, 36)))
    start_desc = OMNI.descriptor(real[:, :1])

    class Doubling:
        def predict(self, genotypes):
            return start_desc + 2 * (OMNI.descriptor(real) - start_desc), np.zeros(len(genotypes))

    row = check_direct(Doubling(), np.zeros((20, 36)), real, OMNI, 0.015)
    d = real[:, -1, POS][:, :2] - real[:, 0, POS][:, :2]
    assert row["slope"] == pytest.approx(2.0)
    assert row["error_median_l"] == pytest.approx(np.median(np.linalg.norm(d, axis=1)) / 3.0 / 0.015)
    assert np.isnan(row["disagreement_spearman"]) and np.isnan(row["turn_violation_median_l"])


def test_a_model_of_another_run_is_refused(tmp_path):
    from daqd import h5

    run_a, model_a, _ = tiny_run(tmp_path, "daqd")
    run_b, _, _ = tiny_run(tmp_path, "daqd-inv")
    with pytest.raises(h5.FormatError, match="is not the model of"):
        model_check(model_a, run_b, tmp_path / "x.csv")
    assert not (tmp_path / "x.csv").exists()


def test_the_model_check_figure_reads_the_checks(tmp_path):
    from daqd.cli import main

    rows = [{c: 0 for c in COLUMNS} | {"algorithm": a, "seed": s, "n_evals": n, "error_median_l": 5.0 - n / 500,
                                         "slope": 1.5, "turn_violation_median_l": 2.0 if a != "mqd" else np.nan,
                                         "disagreement_spearman": 0.3 if a != "mqd" else np.nan}
            for a in ("mqd", "daqd", "daqd-inv") for s in (0, 1) for n in (200, 600, 1000)]
    csv = tmp_path / "checks.csv"
    pd.DataFrame(rows).to_csv(csv, index=False)
    assert main(["plot", "model-check", "--csvs", str(csv), "--out", str(tmp_path / "mc.png")]) == 0
    assert (tmp_path / "mc.png").read_bytes()[:4] == b"\x89PNG"
    bad = tmp_path / "bad.csv"
    bad.write_text("a,b\n1,2\n")
    assert main(["plot", "model-check", "--csvs", str(bad), "--out", str(tmp_path / "no.png")]) == 2
    assert not (tmp_path / "no.png").exists()


def test_rotation_vector_wraps_are_counted_at_pi():
    """A body turning steadily about z: its rotation vector's angle runs to pi and flips to
    -pi once per turn; a body turning back and forth below pi never wraps."""
    from scipy.spatial.transform import Rotation

    from daqd.model_check import rotvec_wraps

    yaw = np.linspace(0, 3.5 * np.pi, 301)  # passes pi and 3 pi: two wraps
    states = np.zeros((2, 301, 48))
    states[0, :, ROTVEC] = Rotation.from_euler("z", yaw[:, None]).as_rotvec()
    states[1, :, ROTVEC] = Rotation.from_euler("z", 0.9 * np.pi * np.sin(yaw)[:, None]).as_rotvec()
    np.testing.assert_array_equal(rotvec_wraps(states), [2, 0])
