"""Atomic writes (daqd.atomic, h5.write_file): whole files or none, even on a full disk."""

import errno

import numpy as np
import pytest

from daqd import atomic, h5
from daqd.cli import main

from full_disk import FULL, on_a_full_disk as _on_a_full_disk


def test_a_failed_write_keeps_the_previous_file_and_names_the_target(tmp_path):
    target = tmp_path / "table.csv"
    target.write_text("old\n")
    with pytest.raises(OSError) as e:
        with atomic.replacing(target) as tmp:
            tmp.write_text("half a tab")
            raise OSError(errno.ENOSPC, "No space left on device", str(tmp))
    assert e.value.errno == errno.ENOSPC and e.value.filename == str(target)
    assert target.read_text() == "old\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["table.csv"]  # no temporary left
    with pytest.raises(ZeroDivisionError):  # the writer's own error: raised as it is, temporary removed
        with atomic.replacing(target) as tmp:
            tmp.write_text("x")
            1 / 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["table.csv"]


def test_writers_create_parent_directories(tmp_path):
    from daqd.render.files import write_animation

    frames = np.zeros((2, 4, 6, 3), np.uint8)
    out = write_animation(frames, tmp_path / "new" / "dir" / "x.gif", fps=5)
    assert out.is_file()
    assert atomic.write_text(tmp_path / "a" / "b.md", "x").read_text() == "x"


def test_a_figure_format_matplotlib_cannot_write_is_refused_before_drawing(tmp_path, capsys, monkeypatch):
    from daqd import plots

    csv = tmp_path / "se.csv"
    csv.write_text("algorithm,n_evals,n_seeds,size_median,qd_score_median\n")
    monkeypatch.setattr(plots, "sample_efficiency", lambda *a: pytest.fail("drew before checking --out"))
    assert main(["plot", "sample-efficiency", "--csv", str(csv), "--out", str(tmp_path / "fig.h5")]) == 2
    assert "unknown figure format '.h5'" in capsys.readouterr().err


def test_hdf5_files_are_built_in_memory_with_the_bytes_hdf5_writes(tmp_path):
    # what the file would hold had HDF5 written it to disk itself (the former way)
    import h5py

    arrays = {"big": np.random.default_rng(0).random((3000, 4)), "g": {"ints": np.arange(5), "s": np.array(["a", "bc"])}}
    ours = h5.write_file(tmp_path / "ours.h5", "daqd.run", arrays, attrs={"task": "omni"}, config={"x": 1}, seed=3)
    direct = tmp_path / "direct.h5"
    with h5py.File(direct, "w", libver=("earliest", "v110"), track_order=False) as f:
        h5._write_root_attrs(f, "daqd.run", {"task": "omni"}, {"x": 1}, 3)
        h5._write_tree(f, arrays, True)
    assert ours.read_bytes() == direct.read_bytes()


# --- a full disk (tests/full_disk.py) ------------------------------------------------


def _assert_nothing_left(result, name):
    assert result["listing"] == ["filler", "old.csv"], result  # neither a temporary nor a truncated file
    assert result["old"] == "old\n"
    assert f"{FULL}/{name}" in result["error"] and "No space left on device" in result["error"], result


def test_an_hdf5_write_to_a_full_disk_fails_cleanly():
    result = _on_a_full_disk('''
        import numpy as np
        from daqd import h5
        for name, n in (("small.h5", 3000), ("run.h5", 100_000)):  # HDF5 itself: a truncated file, then a crash
            try:
                h5.write_file("/mnt/" + name, "daqd.run", {"a": np.random.default_rng(0).random(n)}, compress=False)
                result[name] = "written"
            except OSError as e:
                result[name] = f"{e.filename}: {e.strerror}"
        result["error"] = result["run.h5"]
    ''')
    _assert_nothing_left(result, "run.h5")
    assert "/mnt/small.h5" in result["small.h5"]


@pytest.mark.parametrize("what", ["csv", "png", "gif"])
def test_tables_figures_and_animations_on_a_full_disk_fail_in_one_line(tmp_path, what):
    trial = tmp_path / "trial.h5"
    summary = {"repertoire": "qd", "damage": "none", "world": "sim", "seed": 0, "success": True, "termination": "goal",
               "actions": 7, "collisions": 0, "contacts": 0, "final_distance": 0.1, "repertoire_size": 5}
    h5.write_file(trial, "daqd.navigation_trial", {"poses": np.zeros((1, 3))}, attrs={"summary": summary}, seed=0)
    csv = tmp_path / "navigation.csv"
    assert main(["aggregate", "navigation", "--trials", str(trial), "--out", str(csv)]) == 0
    argv = {"csv": ["aggregate", "navigation", "--trials", str(trial), "--out", f"{FULL}/out.csv"],
            "png": ["plot", "navigation", "--csv", str(csv), "--out", f"{FULL}/out.png"]}
    if what == "gif":
        code = '''
            import numpy as np
            from daqd.render.files import write_animation
            try:
                write_animation(np.zeros((3, 40, 60, 3), np.uint8), "/mnt/out.gif", fps=5)
            except OSError as e:
                result["error"] = f"{e.filename}: {e.strerror}"
        '''
    else:
        code = f'''
            import contextlib, io
            from daqd.cli import main
            err = io.StringIO()
            with contextlib.redirect_stderr(err):
                result["rc"] = main({argv[what]!r})
            result["error"] = err.getvalue()
        '''
    result = _on_a_full_disk(code)
    _assert_nothing_left(result, f"out.{what}")
    if what != "gif":
        assert result["rc"] == 2 and len(result["error"].strip().splitlines()) == 1, result
