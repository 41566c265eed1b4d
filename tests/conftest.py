import sys
from pathlib import Path

import pytest

# tests import their shared fakes and helpers as plain modules
sys.path.insert(0, str(Path(__file__).parent))

from workflows import SMOKE, SmokeRun, copy_workflow, hashes, snakemake  # noqa: E402


#: fixtures that exist once per test session (the smoke run) or once per machine (the Slurm
#: test cluster): every test that needs one runs on the same pytest-xdist worker
ONCE = {"smoke", "cluster"}


def pytest_collection_modifyitems(config, items):
    """Groups for `--dist loadgroup` (pyproject's addopts): the tests of the smoke run and of
    the Slurm cluster in one group, so that neither is built twice; every other test with
    the rest of its module, so that module-scoped fixtures are built once."""
    for item in items:
        group = "smoke" if ONCE & set(item.fixturenames) else item.module.__name__
        item.add_marker(pytest.mark.xdist_group(group))


@pytest.fixture
def one_torch_thread():
    """One torch thread for the test: with tiny tensors OpenMP's synchronisation costs
    dominate, and explode on a shared machine."""
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.fixture(scope="session")
def smoke(tmp_path_factory):
    """The smoke preset run once (`snakemake -c2`) in a fresh copy of the workflow, for
    the workflow tests and as the local reference of the Slurm tests. Tests may run more
    in it; ``.hashes`` is what the run itself wrote."""
    wf = SmokeRun(copy_workflow(tmp_path_factory.mktemp("smoke") / "wf"))
    snakemake(wf, "-c2", "--configfile", SMOKE, "--show-failed-logs", timeout=1800)
    wf.hashes = hashes(wf)
    return wf
