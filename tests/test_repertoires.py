"""The navigation registry (daqd.repertoires): its entries are consistent, and a new
repertoire kind is one entry, which the schema, the tables, the figures, the trial
files' names and the workflow's targets all pick up."""

from __future__ import annotations

import os
import subprocess
import sys

import pandas as pd
import pytest

from daqd import aggregate, plots, repertoires
from daqd.algorithms import ALGORITHMS
from daqd.hexapod.sim import REALITY_GAP, Perturbation
from daqd.navigation.rte import NavigationConfig, repertoire_label
from daqd.repertoires import REPERTOIRES, WORLDS, Repertoire
from daqd.schema import build_schema
from workflows import SMOKE, copy_workflow, snakemake

NEW_ENTRY = 'Repertoire("me", "map-elites", "at_b", "MAP-Elites@B", "tab:purple")'
NEW = Repertoire("me", "map-elites", "at_b", "MAP-Elites@B", "tab:purple")


def test_entries_are_consistent():
    assert all(r.algorithm in ALGORITHMS for r in REPERTOIRES.values())
    assert len({r.label for r in REPERTOIRES.values()}) == len({r.colour for r in REPERTOIRES.values()}) == len(REPERTOIRES)
    # the paper's three, and the invariant DA-QD selectable beside them
    assert {"daqd", "qd", "qd_upper", "daqd-inv"} <= set(REPERTOIRES)
    assert REPERTOIRES["qd"].algorithm == REPERTOIRES["qd_upper"].algorithm == "qd"
    for r in REPERTOIRES.values():
        assert repertoire_label(r.algorithm, 500 if r.snapshot == "at_b" else None) == r.name
    assert repertoire_label("random", None) == "random"  # a run no kind reads keeps its algorithm's name


def test_worlds_build_their_perturbations():
    assert list(WORLDS)[0] == repertoires.NOMINAL_WORLD == NavigationConfig().world
    assert WORLDS["sim"].perturbation() == Perturbation()
    assert WORLDS["reality-gap"].perturbation() == REALITY_GAP
    assert NavigationConfig(world="reality-gap").perturbation == REALITY_GAP
    with pytest.raises(ValueError, match="unknown world"):
        repertoires.get_world("moon")


def _trials(kinds):
    return pd.DataFrame([{"repertoire": k, "damage": "none", "world": "sim", "seed": 0, "success": True,
                          "termination": "goal", "actions": 3, "collisions": 0, "contacts": 0,
                          "final_distance": 0.1, "repertoire_size": 10, "source": f"{k}.h5"} for k in kinds])


def test_a_new_kind_is_one_entry(monkeypatch):
    monkeypatch.setitem(REPERTOIRES, NEW.name, NEW)
    nav = build_schema()["properties"]["navigation"]["properties"]
    assert NEW.name in nav["repertoires"]["items"]["enum"]
    assert repertoire_label("map-elites", 200) == "me"
    df = _trials(["qd", "me"])
    assert aggregate.scenarios(df)[2] == ["qd", "me"]
    assert "| damage | world | QD@B | MAP-Elites@B |" in aggregate.navigation_markdown(df)


def test_a_new_kind_is_drawn(monkeypatch, tmp_path):
    monkeypatch.setitem(REPERTOIRES, NEW.name, NEW)
    drawn = []
    monkeypatch.setattr(plots, "_save", lambda fig, out: drawn.append(
        [t.get_text() for ax in fig.axes for t in ax.get_xticklabels()]))
    _trials(["daqd", "me"]).to_csv(tmp_path / "navigation.csv", index=False)
    plots.navigation(tmp_path / "navigation.csv", tmp_path / "navigation.png")
    assert any("MAP-Elites@B" in t for t in drawn[0])


def test_a_new_kind_joins_the_workflow_targets(tmp_path):
    """One entry added to a copy of the package, the schema regenerated with the
    project's command: the kind's trials, its snapshot and its replay are targets.
    daqd-inv (a real entry, not in the default config) joins when listed too."""
    wf = copy_workflow(tmp_path / "wf", with_package=True)
    source = wf / "daqd" / "repertoires.py"
    anchor = '        Repertoire("qd_upper", "qd", "final", "QD@upper", "tab:green"),\n'
    text = source.read_text()
    assert anchor in text
    source.write_text(text.replace(anchor, anchor + f"        {NEW_ENTRY},\n"))
    env = {"PYTHONPATH": str(wf)}  # the copy's package, in the schema command and in Snakemake
    subprocess.run([sys.executable, "-m", "daqd.schema"], cwd=wf, env={**os.environ, **env}, check=True,
                   capture_output=True)
    extra = wf / "nav.yaml"
    extra.write_text("navigation: {repertoires: [daqd-inv, me]}\n")
    out = snakemake(wf, "-n", "-p", "--configfile", SMOKE, extra, "-c2", extra_env=env).stdout
    b = 200  # the smoke preset's sample_efficiency.budget.daqd
    navigate = [line for line in out.splitlines() if "daqd navigate " in line]
    assert any(f"results/discovery/omni/map-elites/seed0/run.h5:{b} " in line for line in navigate)
    assert any("results/discovery/omni/daqd-inv/seed0/run.h5 " in line for line in navigate)
    assert len(navigate) == 2 * 2 * 2  # kinds x damages x worlds, one seed
    discover = next(line for line in out.splitlines() if "--algo map-elites " in line)
    assert f"--snapshots {b} " in discover
    for kind in ("me", "daqd-inv"):
        assert f"results/figures/navigation_replay_{kind}.gif" in out
