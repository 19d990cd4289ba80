"""Stopping a sweep so that every running case keeps what it ran.

A run stops cleanly on Ctrl-C only in the main thread of its process, and a sweep's runs
are tasks in a worker's thread pool, which no signal reaches.  So the sweep stops them
through a file: once ``OUT/STOP`` exists, each run writes its checkpoint and stops at
its next chunk (:meth:`ipsdem.runs.simulation.Simulation.run`), and a case that has not
started does not start.  The sweep's client writes the file on Ctrl-C; it can also be made
by hand (``touch OUT/STOP``) wherever the folder is seen.  The workers of a
local cluster ignore SIGINT (:class:`IgnoreInterrupt`): a Ctrl-C in a terminal reaches
every process of the foreground group, and the dask worker would die of it before its
run could write a checkpoint.

A sweep removes an old stop file as it starts.  On a cluster of one's own, a second Ctrl-C
cancels the tasks, but a task already running goes on until it sees the stop file: wait
for those to stop before running the same sweep again, or a case may run twice at once.
"""

from __future__ import annotations

import signal
import threading
from pathlib import Path

#: the stop file's name in a sweep's output folder
STOP_NAME = "STOP"


def stop_file(out_dir: str | Path) -> Path:
    """The file whose existence stops the sweep writing into ``out_dir``."""
    return Path(out_dir) / STOP_NAME


def request_stop(out_dir: str | Path) -> Path:
    """Ask the sweep's runs to checkpoint and stop; returns the stop file."""
    path = stop_file(out_dir)
    path.write_text("stop requested: each running case writes its checkpoint and stops; "
                    "the sweep removes this file when it starts again\n")
    return path


def clear_stop(out_dir: str | Path) -> None:
    """Remove a stop request left by an earlier sweep into ``out_dir``."""
    stop_file(out_dir).unlink(missing_ok=True)


def _ignore_sigint() -> None:
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)


def worker_plugin():
    """A dask worker plugin that makes the worker process ignore SIGINT."""
    from distributed.diagnostics.plugin import WorkerPlugin

    class IgnoreInterrupt(WorkerPlugin):
        """The worker ignores SIGINT: its runs stop through the stop file instead."""

        name = "ipsdem-ignore-sigint"

        def setup(self, worker):
            loop = getattr(worker, "loop", None)
            # the worker's event loop runs in its process's main thread, where a signal
            # handler can be set
            if loop is not None and hasattr(loop, "add_callback"):
                loop.add_callback(_ignore_sigint)
            else:
                _ignore_sigint()

    return IgnoreInterrupt()
