"""The on-disk cache of compiled kernels goes when any package source changes."""

from __future__ import annotations

from pathlib import Path

import pytest

from isp_core import _jit


def test_cache_dropped_when_a_source_changes(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    pkg = tmp_path / "pkg"
    (pkg / "sub" / "__pycache__").mkdir(parents=True)
    (pkg / "law.py").write_text("X_LAW = 10\n")
    (pkg / "sub" / "kernel.py").write_text("from ..law import X_LAW\n")
    cached = pkg / "sub" / "__pycache__" / "kernel.f-3.py311.nbi"
    monkeypatch.setattr(_jit, "_PACKAGE", pkg)
    monkeypatch.setattr(_jit, "_STAMP", pkg / "__pycache__" / "numba-sources.sha1")

    _jit._drop_stale_cache()  # first import: no stamp yet
    cached.write_bytes(b"index")
    _jit._drop_stale_cache()  # nothing changed: the cache stays
    assert cached.exists()
    # another module's constant changes, the kernel's own file does not
    (pkg / "law.py").write_text("X_LAW = 11\n")
    _jit._drop_stale_cache()
    assert not cached.exists()
