"""The core imports without rclpy (issue: `import isp_core` works with no ROS installed)."""

from __future__ import annotations

import ast
import pkgutil
import subprocess
import sys
from pathlib import Path

import isp_core

CORE_DIR = Path(isp_core.__file__).resolve().parent


def test_no_module_of_the_core_imports_ros() -> None:
    offenders = []
    for path in CORE_DIR.rglob("*.py"):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            names: list[str] = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module:
                names = [node.module]
            for name in names:
                top = name.split(".")[0]
                if top in {"rclpy", "rosidl_runtime_py", "sensor_msgs", "std_msgs"}:
                    offenders.append(f"{path.relative_to(CORE_DIR)}: {name}")
    assert not offenders, offenders


def test_every_core_module_imports_with_rclpy_blocked() -> None:
    modules = [
        m.name
        for m in pkgutil.walk_packages([str(CORE_DIR)], prefix="isp_core.")
        if not m.name.split(".")[-1].startswith("__")
    ]
    # A None entry in sys.modules makes `import rclpy` raise ImportError in the child.
    code = (
        "import sys, importlib\n"
        "for name in ('rclpy', 'sensor_msgs', 'std_msgs'):\n"
        "    sys.modules[name] = None\n"
        f"for m in {modules!r}:\n"
        "    importlib.import_module(m)\n"
        "print('ok', len(sys.argv))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=False
    )
    assert out.returncode == 0, out.stderr[-2000:]
    assert len(modules) > 20
