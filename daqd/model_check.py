"""A run's model on skills it did not choose: a DA-QD's dynamics model, or M-QD's direct
model (genotype -> descriptor), which has only the columns that need no rollout.

A run's prediction records (``/predictions``) only hold the skills its model picked, and
novelty selection picks exactly the over-predictions, so they cannot say whether the model
is any good. Here a fixed set of offspring is bred from the run's final archive with the
loop's own variation (Iso+LineDD, uniform parents), unfiltered; each is simulated once, and
imagined by the model as it stood at every snapshot in the model file and at the end. Per
model, one row:

* ``error_median_l``: median distance between the imagined and the real descriptor, in l,
  with the run's own scoring (member 0 or the members' mean), and with each of the two;
* ``slope``: least-squares k in predicted displacement = k x real displacement (x and y
  pooled, through the origin): > 1, the model amplifies motion;
* ``disagreement_spearman``: rank correlation of the model's disagreement with the error
  (what few-shot selection and the spread limit rely on);
* ``shift_violation_median_l``, ``turn_violation_median_l``: the same genotypes imagined
  from a start moved by +0.3 m in x, and from one turned by 90 degrees: a model of the
  physics predicts the same displacement (turned, for the second); the median distance
  from that, in l;
* ``real_wrap_fraction``, ``imagined_wrap_fraction``: the share of skills whose rotation
  vector wraps (jumps at |angle| = pi) at least once in the real episode and in member 0's
  imagined one. The authors' model sees the rotation vector as an input and predicts its
  change, so a wrap is a discontinuity it has to learn.

M-QD's direct model predicts the descriptor itself: no members, no disagreement, no start
to move, no rollout, so those columns are empty (NaN) in its rows.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from daqd import h5
from daqd.config import check_bounds, param
from daqd.rng import generator
from daqd.tasks import get_task
from daqd.trajectory import POS, ROTVEC

COLUMNS = ("algorithm", "seed", "n_evals", "offspring", "error_median_l", "error_member0_median_l",
           "error_mean_median_l", "slope", "disagreement_spearman", "shift_violation_median_l",
           "turn_violation_median_l", "real_displacement_median", "predicted_displacement_median",
           "real_wrap_fraction", "imagined_wrap_fraction", "run", "model")
#: the equivariance checks: a start moved along x (m), and one turned about z (rad)
SHIFT = 0.3
TURN = np.pi / 2


@dataclass(frozen=True)
class ModelCheckConfig:
    offspring: int = param(300, ge=2, doc="offspring bred from the run's final archive, unfiltered")


def _moved_start(start: np.ndarray, shift: float = 0.0, turn: float = 0.0) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    out = np.asarray(start, np.float64).copy()
    out[POS.start] += shift
    out[ROTVEC] = (Rotation.from_euler("z", turn) * Rotation.from_rotvec(out[ROTVEC])).as_rotvec()
    return out  # body-frame velocities and joints are the same in any pose


def rotvec_wraps(states: np.ndarray) -> np.ndarray:
    """Wraps of the rotation vector per episode, states (..., T+1, 48) -> (...,): steps
    where it jumps by more than pi (a physical 10 ms step turns it by far less; at a wrap
    it jumps by about 2 pi)."""
    r = np.asarray(states)[..., ROTVEC]
    return (np.linalg.norm(np.diff(r, axis=-2), axis=-1) > np.pi).sum(axis=-1)


def _real_displacement(real_states) -> np.ndarray:
    """Final minus start (x, y) of each simulated episode, (B, 2)."""
    return real_states[:, -1, POS][:, :2] - real_states[:, 0, POS][:, :2]


def _slope(pred_d: np.ndarray, real_d: np.ndarray) -> float:
    """Least squares k in pred_d = k real_d (x and y pooled, through the origin)."""
    return float(np.sum(pred_d * real_d) / np.sum(real_d * real_d))


def models_by_count(content, run) -> dict:
    """A model file's model states by the real evaluations each had seen: its snapshots,
    and the final model at the run's count."""
    models = {int(k.split("_")[1]): v for k, v in content.data.get("snapshots", {}).items()}
    models[run.n_evals] = content.data["model"]
    return models


def _displacement(trajectory) -> np.ndarray:
    """Final minus start (x, y) of each member's rollout, (E, B, 2)."""
    pos = trajectory.states[..., POS][..., :2]
    return pos[..., -1, :] - pos[..., 0, :]


def check_model(model, start_state, genotypes, real_states, task, l: float, aggregate: str) -> dict:
    """One row of measures (module docstring) for one model on simulated ``genotypes``."""
    from scipy.stats import spearmanr

    from daqd.models.imagination import aggregate_states, disagreement, imagine

    real_desc = task.descriptor(real_states)
    traj = imagine(model, genotypes, start_state)
    errors = {}
    for mode in ("member0", "mean"):
        desc = task.descriptor(aggregate_states(traj, mode))
        errors[mode] = np.linalg.norm(desc - real_desc, axis=-1) / l
    err = errors[aggregate]
    dis = disagreement(traj, model.config.disagreement)
    real_d = _real_displacement(real_states)
    base = _displacement(traj)
    pred_d = base[0] if aggregate == "member0" else base.mean(axis=0)
    slope = _slope(pred_d, real_d)
    # equivariance: in descriptor units (the omni descriptor is position / 3 m)
    scale = task.position_scale or 1.0
    shifted = _displacement(imagine(model, genotypes, _moved_start(start_state, shift=SHIFT)))
    turned = _displacement(imagine(model, genotypes, _moved_start(start_state, turn=TURN)))
    expected_turn = np.stack([-base[..., 1], base[..., 0]], axis=-1)
    rho = spearmanr(dis, err).statistic if np.ptp(dis) > 0 else np.nan
    return {
        "offspring": len(genotypes),
        "error_median_l": float(np.median(err)),
        "error_member0_median_l": float(np.median(errors["member0"])),
        "error_mean_median_l": float(np.median(errors["mean"])),
        "slope": slope,
        "disagreement_spearman": float(rho),
        "shift_violation_median_l": float(np.median(np.linalg.norm(shifted - base, axis=-1)) / scale / l),
        "turn_violation_median_l": float(np.median(np.linalg.norm(turned - expected_turn, axis=-1)) / scale / l),
        "real_displacement_median": float(np.median(np.linalg.norm(real_d, axis=-1))),
        "predicted_displacement_median": float(np.median(np.linalg.norm(pred_d, axis=-1))),
        "real_wrap_fraction": float(np.mean(rotvec_wraps(real_states) > 0)),
        "imagined_wrap_fraction": float(np.mean(rotvec_wraps(traj.states[0]) > 0)),
    }


def check_direct(model, genotypes, real_states, task, l: float) -> dict:
    """:func:`check_model`'s row for a direct model (module docstring): the error and the
    slope, the displacement read from the descriptor (the omni descriptor is the final
    position over ``task.position_scale``)."""
    real_desc = task.descriptor(real_states)
    pred_desc, _ = model.predict(genotypes)
    err = np.linalg.norm(pred_desc - real_desc, axis=-1) / l
    real_d = _real_displacement(real_states)
    nan = float("nan")
    slope = pred_norm = nan
    if task.position_scale and real_desc.shape[-1] == 2:
        pred_d = (pred_desc - task.descriptor(real_states[:, :1])) * task.position_scale
        slope = _slope(pred_d, real_d)
        pred_norm = float(np.median(np.linalg.norm(pred_d, axis=-1)))
    return {
        "offspring": len(genotypes),
        "error_median_l": float(np.median(err)),
        "error_member0_median_l": nan,
        "error_mean_median_l": nan,
        "slope": slope,
        "disagreement_spearman": nan,
        "shift_violation_median_l": nan,
        "turn_violation_median_l": nan,
        "real_displacement_median": float(np.median(np.linalg.norm(real_d, axis=-1))),
        "predicted_displacement_median": pred_norm,
        "real_wrap_fraction": float(np.mean(rotvec_wraps(real_states) > 0)),
        "imagined_wrap_fraction": nan,
    }


def breed(run, n: int, seed: int) -> np.ndarray:
    """``n`` offspring of the run's final archive by the loop's variation and its config."""
    from daqd.qd.discovery import DiscoveryConfig
    from daqd.qd.variation import emit

    d = DiscoveryConfig(**{k: v for k, v in (run.config.get("discovery") or {}).items()
                           if k in DiscoveryConfig.__dataclass_fields__})
    return emit(run.genotypes, n, generator(seed, "model_check"), iso_sigma=d.iso_sigma, line_sigma=d.line_sigma)


def model_check(model_path, run_path, out, *, cfg: ModelCheckConfig = ModelCheckConfig(), workers: int = 1) -> Path:
    """Write ``out`` (CSV): one row per model snapshot and the final model of a run."""
    from daqd.atomic import write_text
    from daqd.hexapod.evaluator import Evaluator
    from daqd.hexapod.sim import SimConfig
    from daqd.models.direct import DirectModel
    from daqd.models.ensemble import ProbabilisticEnsemble

    run = h5.read_run(run_path)
    content = h5.read_file(model_path, h5.MODEL_FORMATS)
    if content.seed != run.seed or content.config.get("algo") != run.algo:
        raise h5.FormatError(f"{model_path} (algo {content.config.get('algo')!r}, seed {content.seed}) is not the "
                             f"model of {run_path} (algo {run.algo!r}, seed {run.seed})")
    task = get_task(run.task)
    l = float(run.config["archive"]["l"])
    aggregate = (run.config.get("discovery") or {}).get("aggregate", "member0")
    direct = content.format == "daqd.direct_model"
    start = None if direct else np.asarray(content.data["start_state"], np.float64)
    models = models_by_count(content, run)

    genotypes = breed(run, cfg.offspring, run.seed)
    sim = SimConfig(**(run.config.get("sim") or {}))
    with Evaluator(workers=workers, config=sim) as evaluator:
        real = evaluator.evaluate(genotypes).states
    rows = []
    for n_evals in sorted(models):
        if direct:
            row = check_direct(DirectModel.from_state(models[n_evals]), genotypes, real, task, l)
        else:
            row = check_model(ProbabilisticEnsemble.from_state(models[n_evals]), start, genotypes, real, task, l,
                              aggregate)
        rows.append({"algorithm": run.algo, "seed": run.seed, "n_evals": n_evals, **row,
                     "run": str(run_path), "model": str(model_path)})
    table = pd.DataFrame(rows, columns=list(COLUMNS))
    return write_text(out, table.to_csv(index=False))
