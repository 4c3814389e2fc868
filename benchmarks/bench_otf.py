"""Run :mod:`dynmtf.bench.otf` (the suite ships in the package, so ``dynmtf bench`` works
from an installed wheel too): ``python benchmarks/bench_otf.py [--quick]``."""

from dynmtf.bench.otf import main

if __name__ == "__main__":
    main()
