"""The algorithm registry: every algorithm the pipeline knows, and its parts.

An entry names the archive it fills, the emitter that proposes its genotypes
after the random initialisation, the surrogate it trains (model-based
algorithms), the config sections it reads, and how figures draw it. The CLI's
``--algo`` choices, the run file's recorded config, the Snakemake wildcards and
targets, the workflow schema's enums, the plot labels and colours and
``daqd inspect`` all read this table, so a new algorithm is one entry here plus
its parts (see README, "Extending").

Importing this module does not import torch: surrogates are built by
functions that import their models when called. Those imports also say which
code an algorithm runs: ``daqd.stages`` reads them from the functions each
entry names (keep an entry's parts as functions of this module, and an entry
as an ``Algorithm(...)`` call with its name first).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from daqd.hexapod.controller import N_PARAMS
from daqd.hexapod.sim import SimConfig
from daqd.models.config import DirectConfig, EnsembleConfig, InvariantConfig, TrainingConfig
from daqd.qd.archive import ArchiveConfig, UnstructuredArchive
from daqd.qd.discovery import DiscoveryConfig, archive_columns
from daqd.qd.emitters import ImaginationEmitter, IsoLineEmitter, RandomEmitter
from daqd.qd.grid import GridArchive, GridConfig

#: every config section a discovery stage may receive, and its dataclass
CONFIG_SECTIONS = {
    "sim": SimConfig,
    "archive": ArchiveConfig,
    "grid": GridConfig,
    "discovery": DiscoveryConfig,
    "ensemble": EnsembleConfig,
    "training": TrainingConfig,
    "direct": DirectConfig,
    "invariant": InvariantConfig,
}
#: the sections every algorithm reads
COMMON_SECTIONS = ("sim", "discovery")


@dataclass(frozen=True)
class Algorithm:
    name: str
    #: for figures and tables
    label: str
    colour: str
    #: one line for ``daqd discover --help``
    help: str
    #: config sections read besides COMMON_SECTIONS (only these are recorded in the run file)
    sections: tuple[str, ...]
    #: (task, typed sections) -> an empty archive
    make_archive: Callable
    #: (typed sections, surrogate or None) -> the emitter after initialisation
    make_emitter: Callable
    #: (task, typed sections, start state, seed) -> a Surrogate; None for model-free algorithms
    make_surrogate: Callable | None = None
    #: writes a dynamics-model file (``--model-out``), which Table I reuses
    writes_model: bool = False
    #: typed sections -> the sections as this algorithm runs them (its own section applied
    #: to the shared ones), so that the run file records the values used
    resolve: Callable | None = None

    @property
    def model_based(self) -> bool:
        return self.make_surrogate is not None


# -- parts ------------------------------------------------------------------------------


def unstructured_archive(task, typed):
    return UnstructuredArchive.from_config(typed["archive"], task.descriptor_dim, N_PARAMS, extra=archive_columns(task))


def grid_archive(task, typed):
    return GridArchive.for_task(task, typed["grid"], N_PARAMS, extra=archive_columns(task))


def random_emitter(typed, surrogate):
    return RandomEmitter()


def iso_line_emitter(typed, surrogate):
    d = typed["discovery"]
    return IsoLineEmitter(d.iso_sigma, d.line_sigma)


def imagination_emitter(typed, surrogate):
    d = typed["discovery"]
    # the spread limit in l, as metres of final position (checked by typed_sections)
    limit = None if d.max_spread is None else d.max_spread * typed["archive"].l * surrogate.task.position_scale
    return ImaginationEmitter(
        surrogate, iso_line_emitter(typed, None), batch_size=d.batch_size, min_additions=d.min_imagined_additions,
        max_generations=d.max_imagined_generations, stop_on_empty=d.stop_on_empty_imagination,
        max_disagreement=limit,
    )


def dynamics_surrogate(task, typed, start_state, seed):
    from daqd.models.surrogates import DynamicsSurrogate

    return DynamicsSurrogate(task, start_state, typed["ensemble"], typed["training"],
                             aggregate=typed["discovery"].aggregate, seed=seed)


def invariant_sections(typed):
    typed = dict(typed)
    typed["ensemble"], typed["training"], typed["discovery"] = typed["invariant"].apply(
        typed["ensemble"], typed["training"], typed["discovery"])
    return typed


def direct_surrogate(task, typed, start_state, seed):
    from daqd.models.surrogates import DirectSurrogate

    return DirectSurrogate(task, typed["direct"], seed=seed)


# -- the registry -----------------------------------------------------------------------

ALGORITHMS: dict[str, Algorithm] = {
    a.name: a
    for a in (
        Algorithm("random", "Random", "tab:gray", "random search into the unstructured archive",
                  ("archive",), unstructured_archive, random_emitter),
        Algorithm("qd", "QD", "tab:blue", "vanilla QD: unstructured archive, uniform selection, Iso+LineDD",
                  ("archive",), unstructured_archive, iso_line_emitter),
        Algorithm("mqd", "M-QD", "tab:orange", "QD whose offspring are filtered in imagination by a direct surrogate",
                  ("archive", "direct"), unstructured_archive, imagination_emitter, direct_surrogate),
        Algorithm("daqd", "DA-QD", "tab:red", "DA-QD: imagination through a probabilistic dynamics ensemble",
                  ("archive", "ensemble", "training"), unstructured_archive, imagination_emitter,
                  dynamics_surrogate, writes_model=True),
        Algorithm("daqd-inv", "DA-QD (invariant model)", "tab:green",
                  "DA-QD with our model (not the paper's): heading-frame state, early stopping on whole "
                  "episodes, uncertainty as the spread of positions (the `invariant` section)",
                  ("archive", "ensemble", "training", "invariant"), unstructured_archive, imagination_emitter,
                  dynamics_surrogate, writes_model=True, resolve=invariant_sections),
        Algorithm("map-elites", "MAP-Elites", "tab:purple",
                  "MAP-Elites: grid archive over the descriptor bounds, uniform selection, Iso+LineDD",
                  ("grid",), grid_archive, iso_line_emitter),
    )
}


def get_algorithm(name: str) -> Algorithm:
    try:
        return ALGORITHMS[name]
    except KeyError:
        raise ValueError(f"unknown algorithm {name!r}; choose one of {list(ALGORITHMS)}") from None


def sections_of(name: str) -> tuple[str, ...]:
    """The config sections algorithm ``name`` reads, in a fixed order."""
    return COMMON_SECTIONS + get_algorithm(name).sections


def typed_sections(name: str, task, stage: dict) -> dict:
    """The validated dataclass of every section algorithm ``name`` reads, from
    the stage config ``stage`` (section -> mapping); unknown sections are errors,
    and so are unknown keys or bad values in a known section the algorithm does not
    read (checked, then left out)."""
    from daqd.config import ConfigError, from_dict

    unknown = sorted(set(stage) - set(CONFIG_SECTIONS))
    if unknown:
        raise ConfigError(f"unknown config section{'s' if len(unknown) > 1 else ''} {unknown}; "
                          f"known: {sorted(CONFIG_SECTIONS)}")
    typed = {s: from_dict(CONFIG_SECTIONS[s], stage.get(s), s) for s in sections_of(name)}
    for s in sorted(set(stage) - set(typed)):
        from_dict(CONFIG_SECTIONS[s], stage[s], s)  # a typo is an error even where it would change nothing
    # task-dependent defaults are resolved here, so the run file records the values used
    for section in ("archive", "grid"):
        if section in typed:
            typed[section] = typed[section].for_task(task)
    spec = get_algorithm(name)
    if spec.resolve is not None:
        typed = spec.resolve(typed)
    _check_combinations(spec, task, typed)
    return typed


def _check_combinations(spec: Algorithm, task, typed: dict) -> None:
    """Settings that are valid alone but not together, refused before any compute."""
    from daqd.config import ConfigError

    d, ens = typed["discovery"], typed.get("ensemble")
    if d.max_spread is not None and spec.model_based:
        if ens is None or ens.disagreement != "position":
            raise ConfigError("discovery.max_spread limits the spread of the members' final positions: "
                              "it needs ensemble.disagreement: position (a dynamics ensemble)")
        if task.position_scale is None:
            raise ConfigError(f"discovery.max_spread is in l of a position descriptor; the {task.name} "
                              "task's descriptor is no position")
    if ens is not None and ens.state == "heading" and typed["sim"].base_velocity_frame != "body":
        raise ConfigError("ensemble.state: heading turns body-frame base velocities into the heading frame: "
                          "it needs sim.base_velocity_frame: body")
