"""Where etmpc's warnings point: at the user's line, however deep inside etmpc they are raised."""

from __future__ import annotations

import os
import sys
from types import FrameType

_PACKAGE = os.path.dirname(os.path.abspath(__file__)) + os.sep


def user_stacklevel() -> int:
    """The ``stacklevel`` for a ``warnings.warn`` called in etmpc that names the first frame outside
    the package: the user's call (``simulate``, ``ctrl.step``, ``calibrate_kappa``, …), whichever
    path led to the warning (a fixed level named ``sys:1`` for a controller stepped directly)."""
    frame: FrameType | None = sys._getframe(1)  # the function that calls warnings.warn
    level = 1
    while frame is not None and os.path.abspath(frame.f_code.co_filename).startswith(_PACKAGE):
        frame = frame.f_back
        level += 1
    return level
