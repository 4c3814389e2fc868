"""Run :mod:`dynmtf.bench.restore` (the suite ships in the package, so ``dynmtf bench`` works
from an installed wheel too): ``python benchmarks/bench_restore.py [--quick]``."""

from dynmtf.bench.restore import main

if __name__ == "__main__":
    main()
