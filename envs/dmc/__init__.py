"""DM Control tasks: MJX ports (``base.py`` and one module per domain) and
MuJoCo C on host threads (``native.py``).

Two messages that say nothing about a user's run are kept off the terminal
(anything else passes through): importing MJX prints "Failed to import warp"
(and mujoco_warp) when the optional MuJoCo Warp backend is not installed, which
these tasks (MJX's JAX implementation) never need; and MuJoCo 4 warns, through
dm_control's absl logger, that dm_control's own cheetah.xml uses the
deprecated compiler attribute ``settotalmass`` (the compiled model is the
same).
"""

import contextlib
import io
import logging

_printed = io.StringIO()
with contextlib.redirect_stdout(_printed):
    from mujoco import mjx  # noqa: F401
for _line in _printed.getvalue().splitlines():
    if not _line.startswith(("Failed to import warp:", "Failed to import mujoco_warp:")):
        print(_line)


class _DropSettotalmass(logging.Filter):
    def filter(self, record: logging.LogRecord) -> bool:
        return "compiler attribute 'settotalmass' is deprecated" not in record.getMessage()


logging.getLogger("absl").addFilter(_DropSettotalmass())
