"""Every command README.md shows runs as written, in a fresh shell set up as it says.

Each command line of the README's ``bash`` blocks runs in its own ``bash -c`` with a
clean environment (``env -i`` plus HOME, a basic PATH and this test's isolated ROS
domain) that does only the README's set-up lines (``source .venv/bin/activate``,
``source ros2_ws/install/setup.bash``), in a scratch directory that looks like the
repository root (``config``, ``.venv``, ``ros2_ws``, ``bench`` linked), so the runs' output
stays there.

How each command is run:

* the quick offline runs (``isp-sim`` without ``--monte-carlo`` or ``--from-bag``), and
  ``isp_record recover`` on a bag cut short as by a ``kill -9``, for real;
* the three nodes as written plus ``-p no_such.name:=0``: that they are found, load the
  README's files and names and refuse the extra typo (exit 2) before creating a node;
* everything else (``isp-graph`` runs, ``isp_record``, ``isp_play``, ``isp_conformance``,
  the report) with ``--help``: found, imports and parses (exit 0).

``make ...`` lines (the whole build) are not run here; a command whose first word is none
of the above fails the test, so a new README command needs a rule here.
"""

from __future__ import annotations

import os
import re
import shlex
import struct
import subprocess
from pathlib import Path

import pytest
from conftest import REPO, _require_build

pytestmark = pytest.mark.ros

README = REPO / "README.md"
SETUP_RE = re.compile(r"^source \S+$")
NODES = ("isp_plant", "isp_controller", "isp_swing_table")
HELP_ONLY = ("isp-graph", "isp_record", "isp_play", "isp_conformance", "python")


def _bash_lines() -> list[str]:
    """Command lines of the README's bash blocks, comments removed."""
    text = README.read_text(encoding="utf-8")
    lines: list[str] = []
    for block in re.findall(r"```bash\n(.*?)```", text, flags=re.S):
        for raw in block.splitlines():
            line = re.sub(r"\s+#.*$", "", raw).strip()
            if line and not line.startswith("#"):
                lines.append(line)
    return lines


LINES = _bash_lines()
SETUP = [ln for ln in LINES if SETUP_RE.match(ln)]
COMMANDS = [ln for ln in LINES if not SETUP_RE.match(ln) and not ln.startswith("make ")]


def test_readme_shows_the_setup_and_the_commands() -> None:
    assert SETUP == ["source .venv/bin/activate", "source ros2_ws/install/setup.bash"]
    first = {shlex.split(c)[0] for c in COMMANDS}
    assert {"isp-sim", "isp-graph", "isp_record", "isp_play", "isp_conformance"} <= first
    assert set(NODES) <= first


@pytest.fixture(scope="module")
def root(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A scratch directory that looks like the repository root to the README's commands."""
    _require_build()
    top = tmp_path_factory.mktemp("readme")
    for name in ("config", ".venv", "ros2_ws", "bench"):
        (top / name).symlink_to(REPO / name)
    return top


def _clean_env(ros_env: dict[str, str]) -> dict[str, str]:
    return {
        "HOME": os.environ.get("HOME", "/root"),
        "PATH": "/usr/local/bin:/usr/bin:/bin",
        "LANG": "C.UTF-8",
        "ROS_DOMAIN_ID": ros_env["ROS_DOMAIN_ID"],
        "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
    }


def _shell(
    command: str, cwd: Path, env: dict[str, str], timeout_s: float = 240.0
) -> tuple[int, str]:
    script = " && ".join([*SETUP, command])
    proc = subprocess.run(
        ["bash", "-c", script],
        cwd=cwd,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        timeout=timeout_s,
    )
    return proc.returncode, proc.stdout


def _crashed_bag(root: Path) -> None:
    """``bags/crashed``: an MCAP bag whose recorder was killed (no footer, no metadata)."""
    from isp_core.bag import BagWriter, make_qos

    full = root / "bags" / "full"
    with BagWriter(full, compression="lz4", chunk_size_bytes=4096) as w:
        w.add_topic("/a", "std_msgs/msg/Float64MultiArray", [make_qos(7)])
        for k in range(2000):
            # a Float64MultiArray in CDR: header, empty layout, one double
            raw = b"\x00\x01\x00\x00" + bytes(8) + (1).to_bytes(4, "little") + bytes(4)
            w.write("/a", raw + struct.pack("<d", float(k)), log_time_ns=k * 1_000_000)
    data = next(full.glob("*.mcap")).read_bytes()
    crashed = root / "bags" / "crashed"
    crashed.mkdir(parents=True)
    (crashed / "crashed_0.mcap").write_bytes(data[: len(data) * 2 // 3])


@pytest.mark.parametrize("command", COMMANDS)
def test_readme_command_runs_as_written(command: str, root: Path, ros_env: dict[str, str]) -> None:
    env = _clean_env(ros_env)
    words = shlex.split(command)
    exe = words[0]
    if exe == "isp-sim" and "--monte-carlo" not in words and "--from-bag" not in words:
        code, out = _shell(command, root, env)
        assert code == 0, out[-3000:]
        assert "done in" in out, out[-3000:]
        return
    if exe == "isp_record" and words[1:2] == ["recover"]:
        _crashed_bag(root)
        code, out = _shell(command, root, env)
        assert code == 0, out[-3000:]
        assert "recovered" in out and "Traceback" not in out, out[-3000:]
        assert (root / words[3] / "metadata.yaml").is_file()
        return
    if exe in NODES:
        code, out = _shell(f"{command} -p no_such.name:=0", root, env, timeout_s=60.0)
        assert code == 2, out[-3000:]
        errors = [ln for ln in out.splitlines() if "configuration error" in ln]
        assert len(errors) == 1, out[-3000:]
        assert "no_such.name" in errors[0]
        assert "config/scenarios" not in errors[0]  # the README's own file and -p pass
        return
    if exe in HELP_ONLY or exe == "isp-sim":
        prog = exe
        if exe == "python":  # python -m module, or python script.py
            prog = " ".join(words[:3] if words[1] == "-m" else words[:2])
        code, out = _shell(f"{prog} --help", root, env, timeout_s=60.0)
        assert code == 0, out[-3000:]
        assert out.lstrip().startswith("usage:"), out[-3000:]
        return
    pytest.fail(f"README command with no rule in this test: {command}")


def test_executables_are_found_without_the_workspace(root: Path, ros_env: dict[str, str]) -> None:
    """``.venv/bin`` alone gives every executable; the offline ones run without ROS."""
    env = _clean_env(ros_env)
    names = ["isp-sim", "isp-graph", *NODES, "isp_record", "isp_play", "isp_conformance"]
    script = "source .venv/bin/activate && " + " && ".join(f"type -P {n}" for n in names)
    proc = subprocess.run(
        ["bash", "-c", script], cwd=root, env=env, capture_output=True, text=True, timeout=60
    )
    assert proc.returncode == 0, proc.stderr
    assert all(line.startswith(str(REPO / ".venv" / "bin")) for line in proc.stdout.split())
    proc = subprocess.run(
        ["bash", "-c", "source .venv/bin/activate && isp_record info bags/none"],
        cwd=root,
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert "Traceback" not in proc.stderr and "PackageNotFoundError" not in proc.stderr
    assert proc.stderr.strip().startswith("isp_record info:"), proc.stderr
