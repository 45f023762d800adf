"""The first-run notice: one line while the kernels compile, nothing when they load."""

from __future__ import annotations

import io
import threading

from isp_core.cli.warm import compile_notice


class _Stream(io.StringIO):
    def __init__(self) -> None:
        super().__init__()
        self.written = threading.Event()

    def write(self, s: str) -> int:
        n = super().write(s)
        self.written.set()
        return n


def test_a_slow_start_prints_one_line() -> None:
    out = _Stream()
    with compile_notice("isp-sim", after_s=0.01, stream=out):
        assert out.written.wait(10.0)  # the body "compiles" until the notice appeared
    lines = out.getvalue().splitlines()
    assert len(lines) == 1
    assert lines[0].startswith("isp-sim: compiling the numba kernels")


def test_a_quick_start_prints_nothing() -> None:
    out = _Stream()
    with compile_notice("isp-sim", after_s=30.0, stream=out):
        pass
    assert not out.written.wait(0.05)
    assert out.getvalue() == ""
