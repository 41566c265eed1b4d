"""The one kind of failure the ``daqd`` command reports as the user's: :class:`DaqdError`.

Bad input (a config key, a budget, a file of another kind or version, files that do not
belong together) raises a subclass; ``daqd`` prints its message on one line and exits
with status 2. Any other exception is a bug in daqd and keeps its traceback, so that it
cannot pass for bad input. The subclasses live beside the code that raises them
(``ConfigError`` in ``daqd.config``, ``FormatError`` in ``daqd.h5``, ``CheckpointError``
in ``daqd.checkpoint``, ``MazeError`` in ``daqd.navigation.maze``); each is also a
``ValueError``, as it was before this base existed, so that callers catching that keep
working.

One failure is neither: :class:`WorkerDied`, a simulator process killed or crashed
under the command (out of memory, a scheduler's limit). ``daqd`` reports it in one
line too, with exit status 1, and says whether rerunning resumes.
"""

from __future__ import annotations


class DaqdError(Exception):
    """An expected failure caused by the input, not by daqd: its message names the
    problem (and the file or option) in words a user can act on."""


class InputError(DaqdError, ValueError):
    """An input file or argument is not what the command needs (an empty repertoire,
    a CSV without the columns a figure reads, inputs of one table that do not belong
    together); the message names the files."""


class WorkerDied(RuntimeError):
    """A simulator process ended or went silent without answering: killed (out of
    memory, a scheduler's time limit) or crashed inside pybullet. Not the input's fault,
    and not a daqd exception (a worker that raises reports that as a RuntimeError with its
    traceback)."""
