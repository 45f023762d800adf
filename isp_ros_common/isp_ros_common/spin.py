"""Process entry helper: init, spin loop, clean shutdown on SIGINT/SIGTERM.

The loop is ``executor.spin_once(timeout_sec=...)`` on an EventsExecutor (about 4x
cheaper dispatch than the default executor). EventsExecutor.spin() is not used: it
busy-loops and ignores SIGTERM. Between events the node's ``tick(now)`` hook runs
(peer timeouts, start gating, real-time ticks) and returns how long the loop may
sleep before calling it again.

Exit codes: 0 after SIGINT/SIGTERM or a normal end, :data:`EXIT_CONFIG` for a bad
parameter set (or a tool's bad input), :data:`EXIT_PEER_LOST` when a peer vanished
mid-run, :data:`EXIT_ERROR` after an unexpected error or a failed ``close()``. Every
node and tool of the project (the three nodes, ``isp_record``, ``isp_play``) runs
through :func:`run_node`.
"""

from __future__ import annotations

import gc
import os
import signal
import sys
import time
import traceback
from collections.abc import Callable, Sequence
from typing import Any, Protocol

import rclpy
from rclpy.executors import Executor, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from isp_core.config import ConfigError
from isp_ros_common.params import check_ros_args

__all__ = [
    "EXIT_CONFIG",
    "EXIT_ERROR",
    "EXIT_PEER_LOST",
    "PeerLostError",
    "TickedNode",
    "make_executor",
    "run_node",
]

EXIT_ERROR = 1
EXIT_CONFIG = 2
EXIT_PEER_LOST = 3

#: Longest the loop sleeps without looking at signals and the node's hook [s].
MAX_SLEEP_S = 0.05
#: Events taken (without waiting) before the hook runs again when it has work due.
DRAIN_EVENTS = 6


class PeerLostError(RuntimeError):
    """A peer stopped answering mid-run for longer than ``ros.peer_timeout_s``."""


class TickedNode(Protocol):
    """What :func:`run_node` needs from a node besides being an rclpy Node."""

    def tick(self, now_s: float) -> float:
        """Periodic work at monotonic time ``now_s``; returns seconds until next call."""
        ...


def make_executor(events: bool = True) -> Executor:
    """EventsExecutor when available (and ``events``), else the default single-threaded one.

    The default executor is for nodes that need what the EventsExecutor does not give
    (``isp_record --message-info`` reads each message's info).
    """
    if events:
        try:
            from rclpy.experimental import EventsExecutor

            return EventsExecutor()
        except Exception:
            pass
    return SingleThreadedExecutor()


def run_node(
    make_node: Callable[[], Node],
    args: Sequence[str] | None = None,
    *,
    events: bool = True,
    check_args: bool = True,
    usage_errors: tuple[type[Exception], ...] = (),
) -> int:
    """Run one node until SIGINT/SIGTERM, a fatal error or its own end.

    Parameters
    ----------
    make_node : callable
        Builds the node (after ``rclpy.init``); may raise ConfigError.
    args : sequence of str, optional
        Command line (``sys.argv`` when omitted), ROS arguments included.
    events : bool
        Use the EventsExecutor (False: the default executor, see :func:`make_executor`).
    check_args : bool
        Refuse params files and ``-p`` names no node reads (:func:`check_ros_args`)
        before the node exists; False for tools that take other nodes' files.
    usage_errors : tuple of exception types
        Errors of the tool's own input (a bad bag, a missing file): reported on stderr as
        ``<prog>: error: <first line>``, exit code :data:`EXIT_CONFIG`, no traceback.

    Returns
    -------
    int
        Process exit code.
    """
    argv = list(sys.argv if args is None else args)
    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    stop: dict[str, Any] = {"signal": None}

    def _on_signal(signum: int, _frame: object) -> None:
        stop["signal"] = signum

    previous = {sig: signal.signal(sig, _on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    node: Node | None = None
    executor: Executor | None = None
    code = 0
    profiler: Any = None
    try:
        # a typo in a params file or -p would otherwise be ignored by rclpy (the node
        # declares only the names it knows): refused before the node exists
        if check_args:
            check_ros_args(argv)
        node = make_node()
        # What start-up built (modules, numba dispatchers, messages) lives to the end:
        # out of the collector's way, so that its passes during the run stay short.
        gc.collect()
        gc.freeze()
        executor = make_executor(events)
        executor.add_node(node)
        tick = getattr(node, "tick", None)
        note_loop = getattr(node, "note_loop", None)
        timeout = 0.0
        profiler = _start_profiler()
        while stop["signal"] is None and rclpy.ok():
            if timeout <= 0.0:
                # The node has work due now (a real-time tick): take what already
                # arrived first, a few events, so a busy node does not starve its inputs.
                for _ in range(DRAIN_EVENTS):
                    executor.spin_once(timeout_sec=0.0)
            else:
                executor.spin_once(timeout_sec=min(timeout, MAX_SLEEP_S))
            if tick is not None:
                now = time.monotonic()
                if note_loop is not None:
                    note_loop(now)
                timeout = tick(now)
            exit_code = getattr(node, "exit_code", None)
            if exit_code is not None:
                code = int(exit_code)
                break
    except ConfigError as exc:
        _log(node, f"configuration error: {exc}")
        code = EXIT_CONFIG
    except PeerLostError as exc:
        _log(node, f"peer lost: {exc}")
        code = EXIT_PEER_LOST
    except KeyboardInterrupt:
        code = 0
    except usage_errors as exc:
        text = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        print(f"{os.path.basename(argv[0])}: error: {text}", file=sys.stderr, flush=True)
        code = EXIT_CONFIG
    except Exception:
        _log(node, "unexpected error:\n" + traceback.format_exc())
        code = EXIT_ERROR
    finally:
        _stop_profiler(profiler, node)
        # our handler stays through the clean-up: a stop signal now (a launcher stopping a
        # node that is already ending, SIGTERM after SIGINT on a slow machine) must not
        # raise KeyboardInterrupt inside rclpy's destroy or half-way through closing a bag
        if executor is not None:
            try:
                executor.shutdown(timeout_sec=1.0)
            except Exception:
                pass
        if node is not None:
            closer = getattr(node, "close", None)
            if closer is not None:
                try:
                    closer()
                except Exception:
                    # what close() had to finish (a bag's summary, a last block) is lost:
                    # the exit code says so
                    _log(node, "error while closing:\n" + traceback.format_exc())
                    code = code or EXIT_ERROR
            node.destroy_node()
        rclpy.try_shutdown()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return code


#: Debugging aid: with this environment variable set to a directory, each node's
#: loop runs under cProfile and the statistics go to ``<dir>/<node>.prof``.
PROFILE_ENV = "ISP_PROFILE_DIR"


def _start_profiler() -> Any:
    if not os.environ.get(PROFILE_ENV):
        return None
    import cProfile

    prof = cProfile.Profile()
    prof.enable()
    return prof


def _stop_profiler(prof: Any, node: Node | None) -> None:
    if prof is None:
        return
    prof.disable()
    name = node.get_name() if node is not None else f"pid{os.getpid()}"
    prof.dump_stats(os.path.join(os.environ[PROFILE_ENV], f"{name}.prof"))


def _log(node: Node | None, text: str) -> None:
    if node is not None:
        node.get_logger().error(text)
    else:
        print(f"[ERROR] {text}", file=sys.stderr, flush=True)
