"""Plant and controller on two "hosts": network namespaces joined by a veth pair.

Host A (namespace ``ispA<pid>``) runs ``isp_plant`` + ``isp_swing_table`` and a
/diagnostics observer, host B (``ispB<pid>``) runs ``isp_controller``; they talk
over DDS (Fast DDS, UDPv4 only so that nothing bypasses the link through shared
memory; ``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET`` and ``ROS_STATIC_PEERS`` = the
peer's address). Addresses 10.231.x.1/30 and .2/30 exist only inside the two
namespaces; the host's interfaces are never touched; everything is removed in a
``finally``.

Checks, in real time: the loop closes (commands arrive, watchdog ok); with the
link down the watchdog trips (``watchdog: TRIPPED`` on /diagnostics) and clears when
it is back up; with ``tc netem delay`` on B's egress the plant's
``command_latency_median_ms`` rises by about the delay, and with netem 100 % loss
the watchdog trips again. Skipped with the reason where ``ip``/``tc`` are missing,
not root, or namespaces (or the netem qdisc: a kernel module) cannot be made.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import textwrap
import time
from pathlib import Path
from typing import Any

import pytest
from conftest import NODE_EXES, REPO, config_files, find_executable, stop_process, write_params

pytestmark = pytest.mark.ros

SCENARIO = REPO / "config" / "scenarios" / "case1.yaml"
DELAY_MS = 40.0

OBSERVER = textwrap.dedent(
    """
    import json, sys, time, rclpy
    from rclpy.node import Node
    from diagnostic_msgs.msg import DiagnosticArray
    rclpy.init()
    n = Node("two_hosts_observer")
    def on(msg):
        for st in msg.status:
            if st.name.startswith("isp_plant"):
                d = {kv.key: kv.value for kv in st.values}
                d["_t"] = time.monotonic()
                print(json.dumps(d), flush=True)
    n.create_subscription(DiagnosticArray, "/diagnostics", on, 10)
    t_end = time.monotonic() + 120.0
    while time.monotonic() < t_end:
        rclpy.spin_once(n, timeout_sec=0.1)
    """
)


def _run(*cmd: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(list(cmd), capture_output=True, text=True, timeout=10.0)


def _must(*cmd: str) -> None:
    r = _run(*cmd)
    if r.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed: {r.stderr.strip()}")


class Link:
    """Two namespaces and a veth pair between them (created only inside them)."""

    def __init__(self) -> None:
        tag = os.getpid() % 100000
        self.ns = (f"ispA{tag}", f"ispB{tag}")
        self.dev = (f"vA{tag}", f"vB{tag}")
        net = 1 + os.getpid() % 250
        self.addr = (f"10.231.{net}.1", f"10.231.{net}.2")
        self.made: list[str] = []

    def up(self) -> None:
        for ns in self.ns:
            _must("ip", "netns", "add", ns)
            self.made.append(ns)
        # both ends are born inside their namespaces: no host interface ever exists
        _must(
            "ip", "link", "add", self.dev[0], "netns", self.ns[0], "type", "veth",
            "peer", "name", self.dev[1], "netns", self.ns[1],
        )  # fmt: skip
        for ns, dev, addr in zip(self.ns, self.dev, self.addr, strict=True):
            _must("ip", "-n", ns, "addr", "add", f"{addr}/30", "dev", dev)
            _must("ip", "-n", ns, "link", "set", "lo", "up")
            _must("ip", "-n", ns, "link", "set", dev, "up")
            _must("ip", "-n", ns, "route", "add", "224.0.0.0/4", "dev", dev)

    def netem(self, side: int, *spec: str) -> subprocess.CompletedProcess[str]:
        ns, dev = self.ns[side], self.dev[side]
        return _run("ip", "netns", "exec", ns, "tc", "qdisc", "replace", "dev", dev, "root",
                    "netem", *spec)  # fmt: skip

    def clear(self, side: int) -> None:
        _run("ip", "netns", "exec", self.ns[side], "tc", "qdisc", "del", "dev", self.dev[side],
             "root")  # fmt: skip

    def down(self) -> None:
        for ns in self.made:
            _run("ip", "netns", "del", ns)  # removes the veth pair with it


def _host_env(env: dict[str, str], peer: str) -> dict[str, str]:
    out = dict(env)
    out["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SUBNET"
    out["ROS_STATIC_PEERS"] = peer
    out["RMW_IMPLEMENTATION"] = "rmw_fastrtps_cpp"
    # no shared memory between the "hosts" (they share /dev/shm): UDP over the link only
    out["FASTDDS_BUILTIN_TRANSPORTS"] = "UDPv4"
    return out


def _reports(log: Path) -> list[dict[str, Any]]:
    out = []
    for line in log.read_text(errors="replace").splitlines():
        if line.startswith("{"):
            try:
                out.append(json.loads(line))
            except json.JSONDecodeError:
                pass
    return out


def _wait_report(log: Path, cond: Any, after: float, timeout_s: float, what: str) -> dict[str, Any]:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        for rep in _reports(log):
            if rep["_t"] > after and cond(rep):
                return rep
        time.sleep(0.1)  # polling the observer's output file (bounded)
    tail = "\n".join(json.dumps(r) for r in _reports(log)[-4:])
    pytest.fail(f"{what} within {timeout_s} s; last plant reports:\n{tail}")


class TwoHosts:
    """The graph split over the link; :meth:`wait` polls the plant's /diagnostics."""

    def __init__(self, ros_env: dict[str, str], tmp_path: Path) -> None:
        self.env, self.tmp = ros_env, tmp_path
        self.link = Link()
        self.procs: list[subprocess.Popen[bytes]] = []
        self.obs = tmp_path / "observer.log"

    def __enter__(self) -> TwoHosts:
        for tool in ("ip", "tc"):
            if shutil.which(tool) is None:
                pytest.skip(f"`{tool}` (iproute2) is not installed: cannot build the two-host link")
        if os.geteuid() != 0:
            pytest.skip("network namespaces need root")
        try:
            self.link.up()
        except RuntimeError as exc:
            self.link.down()
            pytest.skip(f"cannot make network namespaces here: {exc}")
        try:
            self._start_graph()
        except BaseException:
            self.__exit__()
            raise
        return self

    def __exit__(self, *_exc: object) -> None:
        for p in self.procs:
            if p.poll() is None:
                stop_process(p, grace_s=2.0, term_s=2.0)
        self.link.down()

    def _start(self, name: str, side: int, cmd: list[str]) -> None:
        env = _host_env(self.env, self.link.addr[1 - side])
        with open(self.tmp / f"{name}.log", "wb") as out:
            self.procs.append(
                subprocess.Popen(
                    ["ip", "netns", "exec", self.link.ns[side], *cmd],
                    env=env,
                    stdout=out,
                    stderr=subprocess.STDOUT,
                    start_new_session=True,
                )
            )

    def _start_graph(self) -> None:
        over = write_params(
            self.tmp / "rt.yaml",
            {
                "scenario.duration_s": 300.0,
                "ros.time_mode": "realtime",
                "use_sim_time": False,
                "ros.peer_timeout_s": 30.0,
            },
        )
        files = [*config_files(self.env), SCENARIO, over]
        for name, side in (("isp_plant", 0), ("isp_swing_table", 0), ("isp_controller", 1)):
            cmd = [str(find_executable(*NODE_EXES[name], self.env)), "--ros-args"]
            for f in files:
                cmd += ["--params-file", str(f)]
            self._start(name, side, cmd)
        self._start("observer", 0, [sys.executable, "-c", OBSERVER])

    def wait(self, cond: Any, after: float, timeout_s: float, what: str) -> dict[str, Any]:
        return _wait_report(self.obs, cond, after, timeout_s, what)

    def closed_loop(self) -> dict[str, Any]:
        """Wait until the plant reports a steady loop (commands flowing, watchdog ok)."""
        first = self.wait(
            lambda r: r.get("watchdog") == "ok" and int(r.get("commands_received", 0)) > 200,
            0.0,
            30.0,
            "no commands from the controller on the other host",
        )
        return self.wait(
            lambda r: (
                r.get("watchdog") == "ok"
                and int(r["commands_received"]) > int(first["commands_received"]) + 200
            ),
            first["_t"],
            10.0,
            "the loop does not close steadily across the link",
        )

    def trips_and_recovers(self, cut: Any, restore: Any) -> None:
        """``cut()`` the link: watchdog TRIPPED; ``restore()``: commands back, ok."""
        cut()
        tripped = self.wait(
            lambda r: r.get("watchdog") == "TRIPPED",
            time.monotonic(),
            10.0,
            "watchdog did not trip with the link cut",
        )
        assert int(tripped["watchdog_trips"]) >= 1
        restore()
        self.wait(
            lambda r: (
                r.get("watchdog") == "ok"
                and int(r["commands_received"]) > int(tripped["commands_received"]) + 100
            ),
            time.monotonic(),
            15.0,
            "commands did not return after the link was restored",
        )


def test_loop_closes_across_hosts_and_watchdog_on_link_loss(
    ros_env: dict[str, str], tmp_path: Path
) -> None:
    with TwoHosts(ros_env, tmp_path) as g:
        g.closed_loop()
        ns, dev = g.link.ns[1], g.link.dev[1]

        def restore() -> None:
            _must("ip", "-n", ns, "link", "set", dev, "up")
            _run("ip", "-n", ns, "route", "add", "224.0.0.0/4", "dev", dev)

        g.trips_and_recovers(lambda: _must("ip", "-n", ns, "link", "set", dev, "down"), restore)


def test_netem_delay_shows_as_latency_and_loss_trips_watchdog(
    ros_env: dict[str, str], tmp_path: Path
) -> None:
    with TwoHosts(ros_env, tmp_path) as g:
        base = g.closed_loop()
        r = g.link.netem(1, "delay", f"{DELAY_MS:g}ms")
        if r.returncode != 0:
            pytest.skip(f"tc netem is not available here (kernel sch_netem): {r.stderr.strip()}")
        delayed = g.wait(
            lambda r: float(r.get("command_latency_median_ms", "nan")) >= DELAY_MS,
            time.monotonic() + 1.0,
            10.0,
            f"command latency on /diagnostics did not rise to the {DELAY_MS:g} ms delay",
        )
        assert (
            float(delayed["command_latency_median_ms"])
            >= float(base["command_latency_median_ms"]) + 0.8 * DELAY_MS
        )
        g.trips_and_recovers(
            lambda: g.link.netem(1, "loss", "100%").check_returncode(), lambda: g.link.clear(1)
        )
