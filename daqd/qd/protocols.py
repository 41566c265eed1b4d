"""The contracts the discovery loop relies on, and nothing more.

- :class:`Archive`: what the loop, the run files and the metrics use of an
  archive. Implementations: ``daqd.qd.archive.UnstructuredArchive`` (DA-QD's,
  Cully & Demiris) and ``daqd.qd.grid.GridArchive`` (MAP-Elites).
- :class:`Surrogate`: what a model-based algorithm plugs in (DA-QD's dynamics
  ensemble, M-QD's direct model; ``daqd.models.surrogates``), including what
  ``daqd.experiment`` needs to checkpoint the run and write the model file.
- The emitter protocol lives beside its implementations (``daqd.qd.emitters``).

``tests/test_discovery.py`` checks that every implementation, and every test
fake, has the members and parameters these protocols declare.
"""

from __future__ import annotations

from typing import Mapping, Protocol, runtime_checkable

import numpy as np

from daqd.trajectory import Trajectory


@runtime_checkable
class Archive(Protocol):
    """Entries of (genotype, descriptor, fitness) plus named per-entry ``extra``
    float columns (in a discovery run the task's, then ``disagreement`` (1):
    ``daqd.qd.discovery.archive_columns``).

    Rows never move: a new entry is appended, a replacing one takes its
    predecessor's row. Array properties are read-only views, valid until the
    next ``add``.
    """

    def __len__(self) -> int: ...

    @property
    def genotypes(self) -> np.ndarray: ...

    @property
    def descriptors(self) -> np.ndarray: ...

    @property
    def fitness(self) -> np.ndarray: ...

    @property
    def extra(self) -> dict[str, np.ndarray]: ...

    def add(self, genotypes, descriptors, fitness, extra: Mapping[str, np.ndarray] | None = None) -> np.ndarray:
        """Insert a batch in order, as if one candidate at a time.

        Args:
            genotypes: ``(B, G)``.
            descriptors: ``(B, D)``.
            fitness: ``(B,)``.
            extra: Name -> ``(B, width)`` for some extra columns; missing ones are NaN.

        Returns:
            int8 statuses ``(B,)``: 0 rejected, 1 added, 2 replaced.

        Raises:
            ValueError: A shape does not match the archive, or an extra column is unknown.
        """

    def copy(self) -> "Archive":
        """An independent deep copy (the imagined archive of an iteration)."""

    def state(self) -> dict[str, np.ndarray]:
        """Entries as plain arrays: genotypes, descriptors, fitness and one
        ``(N, width)`` array per extra column (the run file's ``/archive``)."""

    def restore(self, state: Mapping[str, np.ndarray]) -> "Archive":
        """A new archive with this one's settings holding ``state``'s entries,
        which then behaves exactly as the archive that wrote ``state``.

        Args:
            state: As :meth:`state` returned it (or the run file's ``/archive``).

        Returns:
            The new archive; this one is unchanged.

        Raises:
            ValueError: ``state`` is one this archive cannot hold (inconsistent
                shapes; two elites in one grid cell).
        """


@runtime_checkable
class Surrogate(Protocol):
    """A model that predicts what the simulator would return."""

    def predict(self, genotypes: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """What the simulator would return for each genotype, as the model believes.

        Args:
            genotypes: ``(B, G)``.

        Returns:
            Imagined descriptors ``(B, D)``, fitness ``(B,)`` and disagreement
            ``(B,)`` (zeros for a model without an uncertainty).
        """

    def observe(self, genotypes, trajectory: Trajectory, descriptors, fitness) -> None:
        """Every real evaluation, in order (what the model learns from and what
        counts towards the training schedule).

        Args:
            genotypes: ``(B, G)`` as evaluated.
            trajectory: Their real episodes (``daqd.trajectory.Trajectory``).
            descriptors: Their real descriptors ``(B, D)``.
            fitness: Their real fitness ``(B,)``.
        """

    def maybe_train(self, iteration: int, archive: Archive) -> dict | None:
        """Train if the schedule says so (the loop counts the training calls from
        the returns).

        Args:
            iteration: The loop's iteration number.
            archive: The real archive after this iteration's additions.

        Returns:
            None if nothing was trained; otherwise what happened: ``holdout_loss``,
            ``steps``, ``epochs``, ``n_transitions`` (training examples).
        """

    def state(self) -> dict:
        """Everything needed to resume bit for bit, as data (numbers, strings, arrays,
        tensors, lists and dicts: ``daqd.checkpoint.encode_state``). While its
        :meth:`episode_buffer` is taken ``by_reference``, that buffer's counters only."""

    def load_state(self, state: dict, episodes: dict | None = None) -> None:
        """Continue from ``state``, bit for bit.

        Args:
            state: As :meth:`state` returned it (after a checkpoint's round trip).
            episodes: ``{states, actions}``, the newest stored episodes, oldest first,
                to refill an episode buffer whose state was taken by reference;
                None when the state holds the whole buffer.
        """

    def episode_buffer(self):
        """The ``daqd.models.replay.ReplayBuffer`` of whole real episodes this surrogate
        learns from, which a checkpoint stores incrementally, each episode once, instead
        of in :meth:`state`; None when it keeps none."""

    def episode_actions(self, genotypes: np.ndarray, steps: int) -> np.ndarray | None:
        """The actions (B, steps, A) a real episode of each genotype commands, exactly as
        the episode buffer holds them, when the genotype alone determines them; None
        otherwise (a checkpoint then stores the actions instead of deriving them)."""

    def model_state(self) -> dict:
        """The fitted model alone, as arrays (a model file's ``/model``, its snapshots)."""

    def model_arrays(self) -> dict:
        """Everything a model file holds besides snapshots: ``model``,
        ``training_history`` and what the model needs to be used (``start_state``)."""

    def summary(self) -> dict:
        """For inspect and progress: ``kind``, ``architecture``, ``trainings``, losses."""


def missing_members(obj, protocol) -> list[str]:
    """The members of ``protocol`` that ``obj`` (an instance or a class) lacks,
    or whose parameters differ by name (a checked contract, not just duck typing)."""
    import inspect

    missing = []
    for name in sorted(protocol.__protocol_attrs__ if hasattr(protocol, "__protocol_attrs__")
                       else (n for n in vars(protocol) if not n.startswith("_") or n == "__len__")):
        if name.startswith("_") and name != "__len__":
            continue
        want = inspect.getattr_static(protocol, name)
        have = inspect.getattr_static(obj if isinstance(obj, type) else type(obj), name, None)
        if have is None and not isinstance(obj, type):
            have = getattr(obj, name, None)
        if have is None:
            missing.append(name)
            continue
        if callable(want) and callable(have) and not isinstance(want, property):
            want_params = list(inspect.signature(want).parameters)[1:]
            have_params = list(inspect.signature(have).parameters)
            have_params = have_params[1:] if have_params and have_params[0] == "self" else have_params
            if [p for p in want_params] != have_params[: len(want_params)]:
                missing.append(f"{name}{tuple(want_params)}")
    return missing
