"""A pool of persistent simulator processes: params (B, 36) -> Trajectory.

Each worker owns one :class:`HexapodSim`, settled once at start-up. A batch is
cut into contiguous chunks, one per worker, and the results are concatenated
in input order. Every episode starts from an identical settled snapshot in an
identically built world, so results are bit-identical for any number of
workers and any split of the batch.

Workers are started with the 'spawn' context (pybullet and torch are not
fork-safe) and import only numpy/scipy/pybullet code, never torch.
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import os
import signal
import time
import traceback
import weakref
from multiprocessing.connection import wait

import numpy as np

from daqd.errors import WorkerDied
from daqd.hexapod import controller
from daqd.hexapod.sim import HexapodSim, Perturbation, SimConfig
from daqd.trajectory import ACTION_DIM, STATE_DIM, Trajectory

# One thread per worker: BLAS thread pools would only compete with the other
# workers for the same cores (the per-step numpy work is tiny).
_THREAD_ENV = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS")
_STARTUP_TIMEOUT_S = 120.0
_JOIN_TIMEOUT_S = 5.0


def _ended(proc) -> str:
    """How a dead worker ended, in words: a signal by name."""
    proc.join(_JOIN_TIMEOUT_S)  # its pipe closes a moment before it can be reaped
    code = proc.exitcode
    if code is not None and code < 0:
        with contextlib.suppress(ValueError):
            return f"was killed by {signal.Signals(-code).name}"
    return f"died (exit code {code})"


class ParentGone(Exception):
    """The process that started this worker has died: stop computing for nobody."""


def _episodes(sim, batch, parent: int):
    for x in batch:
        # a killed parent (kill -9) cannot tell us; when it dies we are re-parented,
        # so checking between episodes (~0.1 s each) stops us within a second
        if os.getppid() != parent:
            raise ParentGone
        yield sim.episode(x)


def _worker_main(conn, config, removed_legs, perturbation):
    # Ctrl-C reaches the whole process group; the parent handles it and stops us
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    parent = os.getppid()
    try:
        sim = HexapodSim(config, removed_legs, perturbation)
    except BaseException:
        conn.send(("error", traceback.format_exc()))
        return
    conn.send(("ready", sim.start_state()))
    with sim:
        while True:
            try:
                msg = conn.recv()
            except EOFError:  # parent gone
                return
            if msg[0] == "close":
                return
            try:
                step0, cpu0 = sim.step_seconds, time.process_time()
                states, actions = zip(*_episodes(sim, msg[1], parent))
                timing = (sim.step_seconds - step0, time.process_time() - cpu0)
                conn.send(("ok", np.stack(states), np.stack(actions), *timing))
            except ParentGone:
                return
            except BaseException:
                conn.send(("error", traceback.format_exc()))


@contextlib.contextmanager
def _single_threaded_env():
    # spawned children copy os.environ at start, before they import numpy
    saved = {k: os.environ.get(k) for k in _THREAD_ENV}
    os.environ.update({k: "1" for k in _THREAD_ENV})
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _shutdown(procs, conns, graceful=True):
    for conn in conns:
        with contextlib.suppress(OSError, ValueError):
            conn.send(("close",))
    for proc in procs:
        if not graceful and proc.is_alive():
            proc.kill()  # a busy worker would only read "close" after its chunk
    for proc in procs:
        proc.join(_JOIN_TIMEOUT_S)
        if proc.is_alive():
            proc.kill()
            proc.join(_JOIN_TIMEOUT_S)
    for conn in conns:
        conn.close()


class Evaluator:
    """Evaluate controllers in ``workers`` simulator processes (0: in-process).

    ``step_seconds`` accumulates the wall time the workers spent inside
    ``stepSimulation`` and ``cpu_seconds`` the CPU time they spent evaluating
    (both summed over workers), for the benchmark.
    """

    def __init__(
        self,
        workers: int = 1,
        config: SimConfig = SimConfig(),
        removed_legs=(),
        perturbation: Perturbation | None = None,
    ):
        if int(workers) != workers or workers < 0:
            raise ValueError(f"workers must be a non-negative integer, got {workers!r}")
        self.workers = int(workers)
        self.config = config
        self.step_seconds = 0.0
        self.cpu_seconds = 0.0
        self._sim = None
        self._procs, self._conns = [], []
        self._closed = False
        # stops the workers at garbage collection or interpreter exit; holds no reference to self
        self._finalizer = weakref.finalize(self, _shutdown, self._procs, self._conns)
        if self.workers == 0:
            self._sim = HexapodSim(config, removed_legs, perturbation)
            self._start_state = self._sim.start_state()
        else:
            self._start(removed_legs, perturbation)

    def _start(self, removed_legs, perturbation):
        ctx = mp.get_context("spawn")
        with _single_threaded_env():
            for i in range(self.workers):
                parent, child = ctx.Pipe()
                proc = ctx.Process(
                    target=_worker_main,
                    args=(child, self.config, tuple(removed_legs), perturbation),
                    name=f"daqd-sim-{i}",
                    daemon=True,
                )
                proc.start()
                child.close()
                self._procs.append(proc)
                self._conns.append(parent)
        try:
            starts = [reply[0] for reply in self._gather(range(self.workers), "ready", _STARTUP_TIMEOUT_S)]
        except BaseException:
            self.close()
            raise
        self._start_state = starts[0]

    @property
    def start_state(self) -> np.ndarray:
        """The settled state every episode starts from ``(48,)``."""
        return self._start_state.copy()

    def _fail(self, i: int, what: str, error=WorkerDied):
        proc = self._procs[i]
        self._closed = True
        self._finalizer.detach()
        _shutdown(self._procs, self._conns, graceful=False)
        raise error(f"simulator worker {i} ({proc.name}, pid {proc.pid}) {what}")

    def _gather(self, workers, expected: str, timeout: float | None = None) -> list:
        """One reply from each of ``workers``, in order. Waits on every pipe and
        process sentinel at once, so a dead worker is reported as soon as it
        dies, not after the others finish."""
        replies, pending = {}, list(workers)
        deadline = None if timeout is None else time.monotonic() + timeout
        while pending:
            remaining = None if deadline is None else max(0.0, deadline - time.monotonic())
            ready = wait([self._conns[i] for i in pending] + [self._procs[i].sentinel for i in pending], remaining)
            if not ready:
                self._fail(pending[0], f"did not answer within {timeout:.0f} s")
            for i in list(pending):
                if self._conns[i] in ready:
                    replies[i] = self._read(i, expected)
                    pending.remove(i)
                elif self._procs[i].sentinel in ready:
                    self._fail(i, _ended(self._procs[i]))
        return [replies[i] for i in workers]

    def _read(self, i: int, expected: str):
        proc = self._procs[i]
        try:
            msg = self._conns[i].recv()
        except (EOFError, OSError):
            self._fail(i, _ended(proc))
        if msg[0] == "error":
            self._fail(i, f"raised:\n{msg[1]}", RuntimeError)
        if msg[0] != expected:
            self._fail(i, f"sent an unexpected {msg[0]!r} message", RuntimeError)
        return msg[1:]

    def evaluate(self, params) -> Trajectory:
        """Trajectories of a batch of controllers, in input order."""
        params = np.ascontiguousarray(controller.validate_params(params))
        if self._closed:
            raise RuntimeError("this Evaluator is closed")
        if self._sim is not None:
            step0, cpu0 = self._sim.step_seconds, time.process_time()
            episodes = [self._sim.episode(x) for x in params]
            self.step_seconds += self._sim.step_seconds - step0
            self.cpu_seconds += time.process_time() - cpu0
            return self._trajectory([np.stack(e) for e in zip(*episodes)] if episodes else [])
        chunks = np.array_split(params, self.workers)
        busy = [i for i, c in enumerate(chunks) if len(c)]
        for i in busy:
            if not self._procs[i].is_alive():
                self._fail(i, _ended(self._procs[i]))
            try:
                self._conns[i].send(("eval", chunks[i]))
            except OSError:
                self._fail(i, "died (its pipe is broken)")
        parts = self._gather(busy, "ok")
        self.step_seconds += sum(part[2] for part in parts)
        self.cpu_seconds += sum(part[3] for part in parts)
        return self._trajectory([np.concatenate([part[k] for part in parts]) for k in (0, 1)] if parts else [])

    def _trajectory(self, arrays) -> Trajectory:
        if not arrays:
            steps = self.config.episode_steps
            return Trajectory(np.zeros((0, steps + 1, STATE_DIM)), np.zeros((0, steps, ACTION_DIM)))
        return Trajectory(*arrays)

    def close(self):
        """Stop the workers (idempotent)."""
        if self._closed:
            return
        self._closed = True
        if self._sim is not None:
            self._sim.close()
        self._finalizer()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __del__(self):
        with contextlib.suppress(Exception):
            self.close()
