"""Run every benchmark module in bench/ (``make bench``); each writes bench/results/<name>.*
(bench_cartesian, bench_interpolants, bench_kinematics, bench_optimal, bench_service: every
bench_*.py here is found automatically).

Usage: ``python -m bench.run_all [name ...]`` (names without the ``bench_`` prefix).
"""

from __future__ import annotations

import importlib
import pkgutil
import sys
import time
from pathlib import Path


def main(argv: list[str]) -> int:
    here = Path(__file__).parent
    names = sorted(m.name for m in pkgutil.iter_modules([str(here)]) if m.name.startswith("bench_"))
    wanted = {f"bench_{a}" for a in argv}
    failed = []
    for name in names:
        if wanted and name not in wanted:
            continue
        start = time.perf_counter()
        print(f"== {name}", flush=True)
        module = importlib.import_module(f"bench.{name}")
        try:
            module.main()
        except Exception as err:  # keep going: one benchmark failing must not hide the others
            print(f"{name} failed: {type(err).__name__}: {err}", flush=True)
            failed.append(name)
        print(f"== {name} done in {time.perf_counter() - start:.1f} s", flush=True)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
