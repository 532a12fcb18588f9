"""A stand-in for a simulation in a worker process: light to import (a spawned worker imports this
module), it waits inside ``stop_on_signals`` as ``run_scene`` does and leaves marker files."""

import os
import time
from pathlib import Path


def wait_then_mark(marker: str, seconds: float, cleanup_s: float = 0.0) -> int:
    """Write ``<marker>.started``, wait ``seconds``, write ``marker`` saying how the wait ended
    ("finished", or the interruption, after ``cleanup_s`` as a run takes to write its results);
    returns this process's id."""
    from fjfsim.interrupts import stop_on_signals

    Path(marker + ".started").write_text(str(os.getpid()))
    with stop_on_signals():
        try:
            time.sleep(seconds)
        except KeyboardInterrupt as exc:
            time.sleep(cleanup_s)
            Path(marker).write_text(str(exc))
            raise
    Path(marker).write_text("finished")
    return os.getpid()
