"""Clean stops: SIGTERM behaves like Ctrl-C, and a process dies with the process that started it.

Why: ``dvc repro`` killed by SIGTERM used to exit while its stage process ran on and wrote its
outputs afterwards (dvc.lock never updated), and a stage killed by SIGTERM left its MLflow run
RUNNING forever. With SIGTERM raised as KeyboardInterrupt, every ``with`` block unwinds: atomic
writes discard their temporary paths, ``start_run`` ends the run as KILLED, the worker pool
terminates its processes.
"""

from __future__ import annotations

import ctypes
import signal
import sys

_PR_SET_PDEATHSIG = 1  # linux/prctl.h


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised where the process was (a KeyboardInterrupt, so ``except Exception`` cannot eat it)."""


def _raise_terminated(signum: int, frame: object) -> None:
    raise Terminated(f"stopped by signal {signal.Signals(signum).name}")


def die_with_parent(sig: int = signal.SIGTERM) -> None:
    """Ask the kernel to send ``sig`` to this process when its parent exits (Linux; elsewhere a no-op)."""
    if sys.platform.startswith("linux"):
        try:
            ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, int(sig), 0, 0, 0)
        except (OSError, AttributeError):  # pragma: no cover (no prctl in this libc)
            pass


def install_stop_handlers() -> None:
    """SIGTERM raises Terminated; the process gets SIGTERM when its parent (dvc) dies."""
    signal.signal(signal.SIGTERM, _raise_terminated)
    die_with_parent()
