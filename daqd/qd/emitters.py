"""Emitters: how a generation's genotypes are proposed.

The loop drives an emitter as pyribs' ask/tell and QDax's emit -> score -> add ->
``state_update``: ``ask`` takes the archive, the number of genotypes wanted and the
loop's generator (QDax's explicit key), and returns a :class:`Proposal`: the
genotypes, where they came from, and, when a model chose them, what the model
predicted for each (descriptor, fitness, disagreement), which the loop records
beside the real outcome. Once the archive has taken the evaluated batch the loop
calls ``tell`` with what became of each genotype (descriptor, fitness, status),
which a stateful emitter (CMA-ME's, adapting its search distribution) learns from.
Whatever an emitter keeps between generations it gives to the loop's state through
``state``/``load_state`` (data only: ``daqd.checkpoint.encode_state``), so that a
run resumed from a checkpoint breeds exactly what the uninterrupted run would.
The emitters here keep nothing (their state is empty): all their randomness is
the loop's generator.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from daqd.hexapod.controller import N_PARAMS
from daqd.qd.variation import emit, random_genotypes

#: where a proposal came from (the run file's ``/metrics/source`` column)
SOURCES = ("random", "variation", "imagination")


@dataclass
class Proposal:
    """One generation's genotypes for real evaluation, and where they came from.

    Raises:
        ValueError: ``source`` is not one of :data:`SOURCES` (a bug in an emitter).
    """

    genotypes: np.ndarray
    source: str
    #: a model's predictions for each genotype: descriptors (B, D), fitness (B,), disagreement (B,)
    predicted: dict[str, np.ndarray] | None = None
    #: per-proposal statistics for the metrics row (imagined generations, imagined archive size)
    stats: dict = field(default_factory=dict)

    def __post_init__(self):
        if self.source not in SOURCES:
            raise ValueError(f"unknown proposal source {self.source!r}; known: {list(SOURCES)}")

    def __len__(self) -> int:
        return len(self.genotypes)

    def head(self, n: int) -> "Proposal":
        """The first ``n`` genotypes (the budget or a snapshot cuts a generation)."""
        predicted = None if self.predicted is None else {k: v[:n] for k, v in self.predicted.items()}
        return Proposal(self.genotypes[:n], self.source, predicted, dict(self.stats))


class Emitter(Protocol):
    """What the loop drives each generation: ``ask``, evaluate, add, ``tell``."""

    def ask(self, archive, n: int, rng: np.random.Generator) -> Proposal:
        """Propose genotypes for real evaluation.

        Args:
            archive: The real archive (read, never changed).
            n: How many are wanted; an imagination emitter may propose more or
                fewer (the loop cuts to the room left; none ends the run).
            rng: The loop's generator, the emitter's only randomness.

        Returns:
            The :class:`Proposal`.
        """

    def tell(self, archive, proposal: Proposal, descriptors: np.ndarray, fitness: np.ndarray,
             status: np.ndarray) -> None:
        """Learn what became of a proposal once the archive took it.

        Args:
            archive: The real archive after the addition.
            proposal: As evaluated (cut to the room left).
            descriptors: Real descriptors ``(B, D)``, in the proposal's order.
            fitness: Real fitness ``(B,)``.
            status: The archive's int8 statuses ``(B,)`` (0 rejected, 1 added, 2 replaced).
        """

    def state(self) -> dict:
        """What the emitter keeps between generations, as data (empty if nothing)."""

    def load_state(self, state: dict) -> None:
        """Continue from :meth:`state`.

        Raises:
            ValueError: ``state`` is not one this emitter wrote.
        """


class Stateless:
    """An emitter that keeps nothing between generations: ``tell`` ignores the
    outcome, the state is empty."""

    def tell(self, archive, proposal: Proposal, descriptors, fitness, status) -> None:
        pass

    def state(self) -> dict:
        return {}

    def load_state(self, state: dict) -> None:
        """Raises ValueError unless ``state`` is empty (it is another emitter's)."""
        if state:
            raise ValueError(f"{type(self).__name__} keeps no state, given {sorted(state)}")


@dataclass(frozen=True)
class RandomEmitter(Stateless):
    """Uniform genotypes in [0, 1]^36: random search, and every algorithm's initialisation."""

    genotype_dim: int = N_PARAMS

    def ask(self, archive, n: int, rng: np.random.Generator) -> Proposal:
        return Proposal(random_genotypes(n, self.genotype_dim, rng), "random")


@dataclass(frozen=True)
class IsoLineEmitter(Stateless):
    """Uniform parent selection from the archive, then Iso+LineDD variation."""

    iso_sigma: float = 0.01
    line_sigma: float = 0.2

    def ask(self, archive, n: int, rng: np.random.Generator) -> Proposal:
        genotypes = emit(archive.genotypes, n, rng, iso_sigma=self.iso_sigma, line_sigma=self.line_sigma)
        return Proposal(genotypes, "variation")


@dataclass(frozen=True)
class ImaginationEmitter(Stateless):
    """DA-QD and M-QD: QD in imagination, through a surrogate, from a copy of the
    real archive, until ``min_additions`` imagined additions or ``max_generations``
    imagined generations of ``batch_size``. Proposes every genotype ever accepted
    into the imagined archive (also those replaced later in imagination: the
    authors evaluate them all), with the surrogate's predictions.

    With ``max_disagreement``, an imagined skill more uncertain than that is not offered
    to the imagined archive.

    When nothing was accepted it proposes an ordinary generation of ``fallback``
    (source "variation"), unless ``stop_on_empty`` (the paper's stopping rule),
    when it proposes nothing and the loop ends the run.
    """

    surrogate: object
    variation: IsoLineEmitter
    batch_size: int = 200
    min_additions: int = 100
    #: None: no cap (the authors' code)
    max_generations: int | None = 1000
    stop_on_empty: bool = False
    #: None, or the largest disagreement an imagined skill may have to be added
    max_disagreement: float | None = None

    def ask(self, archive, n: int, rng: np.random.Generator) -> Proposal:
        imagined = archive.copy()
        accepted, predicted = [], []
        n_added = generations = 0
        cap = float("inf") if self.max_generations is None else self.max_generations
        while n_added < self.min_additions and generations < cap:
            offspring = self.variation.ask(imagined, self.batch_size, rng).genotypes
            desc, fit, dis = self.surrogate.predict(offspring)
            if self.max_disagreement is None:
                status = imagined.add(offspring, desc, fit, extra={"disagreement": dis[:, None]})
            else:  # too uncertain to be believed: offered to nothing
                sure = dis <= self.max_disagreement
                status = np.zeros(len(offspring), np.int8)
                status[sure] = imagined.add(offspring[sure], desc[sure], fit[sure],
                                            extra={"disagreement": dis[sure, None]})
            keep = status > 0
            accepted.append(offspring[keep])
            predicted.append((desc[keep], fit[keep], dis[keep]))
            n_added += int(keep.sum())
            generations += 1
        stats = {"imagined_generations": generations, "imagined_size": len(imagined),
                 "model_evals": generations * self.batch_size}
        if n_added == 0:
            if self.stop_on_empty:
                return Proposal(np.empty((0, archive.genotypes.shape[1])), "imagination", None, stats)
            # nothing looked promising within the generation cap: spend one
            # ordinary generation for real rather than stall the budget
            fallback = self.variation.ask(archive, min(self.batch_size, n), rng)
            fallback.stats = stats
            return fallback
        desc, fit, dis = (np.concatenate(parts) for parts in zip(*predicted))
        return Proposal(np.concatenate(accepted), "imagination",
                        {"descriptors": desc, "fitness": fit, "disagreement": dis}, stats)
