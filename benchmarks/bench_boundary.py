"""Speed against error of Wiener's boundary treatments: ``dynmtf.bench.boundary`` as a script.

python benchmarks/bench_boundary.py [--quick | --size N | --long | --rule | --fit-cost [--size N]]
"""

from dynmtf.bench.boundary import main

if __name__ == "__main__":
    main()
