"""Run every ``bench/bench_*.py`` in turn and print its output (what ``make bench`` runs).

Scripts that accept ``--quick`` (the word appears in their source) get it unless
``--full`` is given; the others run with their own defaults. Benchmarks print figures
and assert nothing; a script that fails is reported and the others still run, and the
exit code is 1 if any failed.

    python bench/run_all.py [--full] [--only NAME ...]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent


def main() -> int:
    ap = argparse.ArgumentParser(description="Run every bench/bench_*.py in turn.")
    ap.add_argument("--full", action="store_true", help="do not pass --quick (long runs)")
    ap.add_argument("--only", nargs="+", metavar="NAME", help="e.g. bench_sim bench_plant")
    args = ap.parse_args()
    scripts = sorted(HERE.glob("bench_*.py"))
    if args.only:
        wanted = {n.removesuffix(".py") for n in args.only}
        unknown = wanted - {s.stem for s in scripts}
        if unknown:
            print(f"run_all: no such benchmark: {', '.join(sorted(unknown))}", file=sys.stderr)
            return 2
        scripts = [s for s in scripts if s.stem in wanted]
    failed: list[str] = []
    for script in scripts:
        cmd = [sys.executable, str(script)]
        if not args.full and '"--quick"' in script.read_text(encoding="utf-8"):
            cmd.append("--quick")
        print(f"=== {script.name} {' '.join(cmd[2:])}".rstrip(), flush=True)
        t0 = time.perf_counter()
        # output streams straight through, so long benchmarks show progress
        rc = subprocess.call(cmd, cwd=HERE.parent)
        print(
            f"=== {script.name}: {'ok' if rc == 0 else f'FAILED (exit {rc})'} in "
            f"{time.perf_counter() - t0:.1f} s\n",
            flush=True,
        )
        if rc != 0:
            failed.append(script.name)
    if failed:
        print(f"run_all: failed: {', '.join(failed)}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
