"""Silencing what native libraries print straight to the process's stderr (file descriptor 2).

mediapipe's C++ code (absl logging, TFLite) prints info and warning lines on its first graph run that no
environment variable turns off; around those calls, :func:`native_stderr_silenced` points descriptor 2 at
/dev/null, so a command's stderr holds only its own messages.
"""

from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Iterator


@contextlib.contextmanager
def native_stderr_silenced() -> Iterator[None]:
    """Within the block, whatever anything in the process writes to descriptor 2 is discarded (Python's own
    ``sys.stderr`` is flushed first and works again afterwards)."""
    sys.stderr.flush()
    saved = os.dup(2)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 2)
        yield
    finally:
        sys.stderr.flush()
        os.dup2(saved, 2)
        os.close(saved)
        os.close(devnull)
