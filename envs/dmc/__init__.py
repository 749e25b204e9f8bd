"""DM Control tasks: MJX ports (``base.py`` and one module per domain) and
MuJoCo C on host threads (``native.py``).

Importing MJX prints "Failed to import warp" (and mujoco_warp) when the
optional MuJoCo Warp backend is not installed; these tasks use MJX's JAX
implementation and never need it, so that one message is kept off the
terminal (anything else MJX prints passes through).
"""

import contextlib
import io

_printed = io.StringIO()
with contextlib.redirect_stdout(_printed):
    from mujoco import mjx  # noqa: F401
for _line in _printed.getvalue().splitlines():
    if not _line.startswith(("Failed to import warp:", "Failed to import mujoco_warp:")):
        print(_line)
