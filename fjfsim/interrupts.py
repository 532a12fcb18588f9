"""Stopping cleanly on the signals a terminal or a cluster sends, in this process and in its workers.

SIGINT (Ctrl-C), SIGTERM (``scancel``, a time limit, ``kill``), SIGHUP (the terminal or SSH session
closed), SIGUSR1 / SIGUSR2 (the warning SLURM sends before a time limit with
``--signal=USR1@120``; submitit asks for USR2; Grid Engine's ``-notify``) and SIGXCPU (a soft CPU-time
limit: ``ulimit -t``, Grid Engine's ``s_cpu``) all stop a run the same way. Inside
:func:`stop_on_signals` the first of them raises :class:`~fjfsim.errors.Interrupted` in the main
thread; :func:`fjfsim.runner.run_scene` then writes ``results.json`` with ``complete: false`` and
closes ``run.rrd``, and the ``fjfsim`` command exits with 128 + the signal's number. Later signals
are ignored until the block ends, so that those files are written whole. Each signal is passed on
to this process's child processes, which stop the same way.

:func:`worker_pool` is the process pool of a calibration or a diagnosis (``n_jobs > 1``): its
workers end with the run instead of outliving it (see there).
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import sys
import threading
import time
from concurrent.futures import ProcessPoolExecutor
from contextlib import contextmanager

from .errors import Interrupted, exit_status_of

STOP_SIGNALS = tuple(getattr(signal, name) for name in ("SIGINT", "SIGTERM", "SIGHUP", "SIGUSR1", "SIGUSR2", "SIGXCPU")
                     if hasattr(signal, name))
"""The signals that stop a run (those this platform has)."""

ORPHAN_GRACE_S = 30.0
"""A worker whose parent died is sent SIGTERM, and ended this many seconds later if still running [s]."""

_depth = 0  # nesting of stop_on_signals blocks in the main thread
_received: int | None = None  # the first stop signal of the outermost block


def _forward(signum: int) -> None:
    for child in multiprocessing.active_children():
        try:
            os.kill(child.pid, signum)
        except OSError:  # already gone
            pass


def _raise_once(signum, frame) -> None:
    global _received
    _forward(signum)
    if _received is None:
        _received = signum
        raise Interrupted(signum)


@contextmanager
def stop_on_signals():
    """Within the block, the first stop signal (:data:`STOP_SIGNALS`) raises
    :class:`~fjfsim.errors.Interrupted` and every one is passed on to the child processes; the
    previous handlers come back at the end. Nested blocks share the outermost one's handlers; in a
    thread other than the main one (where Python cannot handle signals) the block changes nothing."""
    global _depth, _received
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    if _depth:
        _depth += 1
        try:
            yield
        finally:
            _depth -= 1
        return
    previous = {s: signal.signal(s, _raise_once) for s in STOP_SIGNALS}
    _depth, _received = 1, None
    try:
        yield
    finally:
        _depth, _received = 0, None
        for s, handler in previous.items():
            signal.signal(s, signal.SIG_DFL if handler is None else handler)  # None: set outside Python


def worker_pool(n_jobs: int) -> ProcessPoolExecutor:
    """A pool of ``n_jobs`` spawned worker processes that end with the run that uses them.

    * A worker stopped by a signal inside a simulation (the run writes its incomplete results)
      then exits, which breaks the pool: no queued simulation starts after a stop.
    * An idle worker exits at once on a stop signal, without a traceback.
    * A worker whose parent process is gone (killed with SIGKILL, out of memory) stops its
      simulation as if sent SIGTERM, and exits at the latest :data:`ORPHAN_GRACE_S` later.
    * ``shutdown()`` called while a KeyboardInterrupt or :class:`~fjfsim.errors.Interrupted`
      propagates (the ``with`` block of a calibration left by Ctrl-C) cancels what has not
      started and passes the signal to the workers, instead of waiting for every queued run.
    """
    return _WorkerPool(n_jobs, mp_context=multiprocessing.get_context("spawn"), initializer=_start_worker)


class _WorkerPool(ProcessPoolExecutor):
    def submit(self, fn, /, *args, **kwargs):
        return super().submit(_call_in_worker, fn, *args, **kwargs)

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        stopping = sys.exc_info()[1]
        if isinstance(stopping, KeyboardInterrupt):
            cancel_futures = True
            signum = stopping.signum if isinstance(stopping, Interrupted) else signal.SIGINT
            for process in list((getattr(self, "_processes", None) or {}).values()):
                try:
                    os.kill(process.pid, signum)
                except OSError:
                    pass
        super().shutdown(wait=wait, cancel_futures=cancel_futures)


def _start_worker() -> None:
    for s in STOP_SIGNALS:
        signal.signal(s, _exit_idle)
    parent = multiprocessing.parent_process()
    if parent is not None:
        threading.Thread(target=_end_with, args=(parent,), name="fjfsim-parent-watch", daemon=True).start()


def _exit_idle(signum, frame) -> None:
    os._exit(128 + signum)


def _end_with(parent) -> None:
    parent.join()  # returns once the parent process has ended

    os.kill(os.getpid(), signal.SIGTERM)
    time.sleep(ORPHAN_GRACE_S)
    os._exit(128 + signal.SIGTERM)


def _call_in_worker(fn, *args, **kwargs):
    try:
        return fn(*args, **kwargs)
    except KeyboardInterrupt as exc:  # stopped by a signal: end the worker, so that nothing queued starts
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(exit_status_of(exc))
