"""The navigation registry: the repertoire kinds RTE navigates with, and the worlds.

A repertoire kind names the omni discovery run it is read from (an algorithm of
:data:`daqd.algorithms.ALGORITHMS`), which archive of that run (its final one, or
the snapshot at B real evaluations: QD@B is the long QD run seen at DA-QD's budget,
not another run) and how tables and figures name and colour it. A world names the
physics a trial runs in. The workflow's wildcards, targets and snapshot options,
the schema's enums, the trial files' ``repertoire`` names, Fig. 5's tables and
figures, ``daqd navigate --world`` and ``daqd render --world`` all read these two
tables, so a new repertoire kind is one entry here (see README, "Extending").

Importing this module imports nothing else of daqd: the tables and figures read it
without the simulator, whose perturbations the worlds build when called.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Literal

#: which archive of the source run a kind is
Snapshot = Literal["final", "at_b"]


@dataclass(frozen=True)
class Repertoire:
    #: the workflow's wildcard and the ``repertoire`` of a trial file's summary
    name: str
    #: the omni discovery run it comes from (a name of daqd.algorithms.ALGORITHMS)
    algorithm: str
    #: "final": the run's final archive; "at_b": its snapshot at B real evaluations
    #: (navigation.qd_snapshot, by default sample_efficiency.budget.daqd)
    snapshot: Snapshot
    #: for figures and tables
    label: str
    colour: str


@dataclass(frozen=True)
class World:
    name: str
    #: () -> the daqd.hexapod.sim.Perturbation of this world
    perturbation: Callable


# -- parts ------------------------------------------------------------------------------


def nominal():
    from daqd.hexapod.sim import Perturbation

    return Perturbation()


def reality_gap():
    from daqd.hexapod.sim import REALITY_GAP

    return REALITY_GAP


# -- the registries ---------------------------------------------------------------------

#: in the order of Fig. 5's columns
REPERTOIRES: dict[str, Repertoire] = {
    r.name: r
    for r in (
        Repertoire("daqd", "daqd", "final", "DA-QD@B", "tab:red"),
        # the invariant DA-QD's repertoire (navigation.repertoires lists it by default)
        Repertoire("daqd-inv", "daqd-inv", "final", "DA-QD (inv.)@B", "tab:olive"),
        Repertoire("qd", "qd", "at_b", "QD@B", "tab:blue"),
        Repertoire("qd_upper", "qd", "final", "QD@upper", "tab:green"),
    )
}

#: the nominal world first: Fig. 5's columns and the default of every stage
WORLDS: dict[str, World] = {
    w.name: w
    for w in (
        World("sim", nominal),
        World("reality-gap", reality_gap),
    )
}
NOMINAL_WORLD = next(iter(WORLDS))


def get_repertoire(name: str) -> Repertoire:
    try:
        return REPERTOIRES[name]
    except KeyError:
        raise ValueError(f"unknown repertoire kind {name!r}; choose one of {list(REPERTOIRES)}") from None


def get_world(name: str) -> World:
    try:
        return WORLDS[name]
    except KeyError:
        raise ValueError(f"unknown world {name!r}; choose one of {list(WORLDS)}") from None


def repertoire_name(algo: str, snapshot: int | None) -> str:
    """The kind a repertoire read from a run of ``algo`` (at evaluation count
    ``snapshot``, or its final archive) is; ``algo`` itself when no kind matches
    (a repertoire navigated by hand)."""
    rule = "final" if snapshot is None else "at_b"
    return next((r.name for r in REPERTOIRES.values() if r.algorithm == algo and r.snapshot == rule), algo)


def order(names, registry: dict) -> list:
    """``names`` (each once) in the registry's order, names it lacks after them, sorted."""
    rank = {name: i for i, name in enumerate(registry)}
    return sorted(set(names), key=lambda n: (rank.get(n, len(rank)), n))
