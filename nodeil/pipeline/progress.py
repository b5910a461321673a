"""Progress bars that stay readable in logs: live on a terminal, one line every 30 s otherwise.

In a log (stderr not a terminal) tqdm's carriage-return redraws pile up into one line of
thousands of characters, and a ``set_postfix`` refresh printed the bar's count as it stood at the
last redraw (``0/500`` after 26 s, then a jump to 333/500). Here, off a terminal, every redraw is
its own line, the postfix waits for the next timed redraw (so the count beside it is current),
and a finished bar leaves its final line (``7/7``) instead of being erased.
"""

from __future__ import annotations

import sys
from typing import Any

from tqdm import tqdm


class _Lines:
    """A stream for tqdm off a terminal: each redraw becomes one log line."""

    def __init__(self, stream: Any):
        self.stream = stream

    def write(self, text: str) -> None:
        for part in text.replace("\r", "\n").split("\n"):
            if part.strip() and not part.startswith("\x1b"):  # skip blank redraws and cursor moves
                self.stream.write(part.rstrip() + "\n")

    def flush(self) -> None:
        self.stream.flush()


class _LogBar(tqdm):
    def set_postfix(self, ordered_dict: Any = None, refresh: bool = True, **kwargs: Any) -> None:
        # a forced refresh would print self.n, which an iterating tqdm only syncs at timed redraws
        super().set_postfix(ordered_dict, refresh=False, **kwargs)


def bar(iterable: Any = None, **kwargs: Any) -> tqdm:
    if sys.stderr.isatty():
        kwargs.setdefault("mininterval", 1.0)
        kwargs.setdefault("leave", True)
        return tqdm(iterable, **kwargs)
    kwargs.setdefault("mininterval", 30.0)
    kwargs["leave"] = True
    kwargs.setdefault("file", _Lines(sys.stderr))
    kwargs.setdefault("ascii", True)
    return _LogBar(iterable, **kwargs)
