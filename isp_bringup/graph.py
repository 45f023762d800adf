"""Shim so that ``python -m isp_bringup.graph`` works from the repository root.

Without a sourced workspace, ``isp_bringup`` resolves to this directory (a
namespace package); this file then loads the real package next to it and runs its
``main``. With ``ros2_ws/install/setup.bash`` sourced the installed package wins and
this file is never used.
"""

import sys
from pathlib import Path

_ROOT = Path(__file__).resolve().parent
sys.path.insert(0, str(_ROOT))
# The repository root also holds the isp_core/ and isp_ros_common/ package
# directories, which would shadow the real packages as namespace packages.
for _pkg in ("isp_ros_common", "isp_core"):
    sys.path.insert(0, str(_ROOT.parent / _pkg))
for _name in [
    m for m in sys.modules if m.split(".")[0] in ("isp_bringup", "isp_core", "isp_ros_common")
]:
    del sys.modules[_name]

from isp_bringup.graph import main  # noqa: E402

if __name__ == "__main__":
    sys.exit(main())
