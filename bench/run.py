"""`make bench`: run every bench/bench_*.py module's ``main()`` in name order.

Each module prints its own rich tables (sizes, times, peak memory, accuracy) to stdout.
``python -m bench.run io classify`` runs only the modules whose names contain those words.
"""

from __future__ import annotations

import importlib
import pkgutil
import sys
import time

import bench


def main(argv: list[str]) -> int:
    names = sorted(m.name for m in pkgutil.iter_modules(bench.__path__)
                   if m.name.startswith("bench_"))
    if argv:
        names = [n for n in names if any(word in n for word in argv)]
    for name in names:
        start = time.perf_counter()
        print(f"\n=== {name} ===", flush=True)
        # Each module's main() reads its own options from sys.argv: not this runner's words.
        sys.argv = [f"bench.{name}"]
        importlib.import_module(f"bench.{name}").main()
        print(f"({name}: {time.perf_counter() - start:.1f} s)", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
