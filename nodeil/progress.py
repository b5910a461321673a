"""Progress bars that stay readable in logs: live on a terminal, one line every 30 s otherwise."""

from __future__ import annotations

import sys
from typing import Any

from tqdm import tqdm


def bar(iterable: Any = None, **kwargs: Any) -> tqdm:
    tty = sys.stderr.isatty()
    kwargs.setdefault("mininterval", 1.0 if tty else 30.0)
    kwargs.setdefault("leave", tty)
    return tqdm(iterable, **kwargs)
