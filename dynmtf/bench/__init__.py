"""The benchmark suites behind ``dynmtf bench``: speed against error, side by side with peers.

:mod:`dynmtf.bench.otf` (the OTF series against a vectorised Gauss–Legendre and the
``scipy.special.jv`` series, against an mpmath reference) and :mod:`dynmtf.bench.restore`
(Wiener and Richardson–Lucy against scikit-image). Each has ``run(quick) -> rows`` and a
``main(argv)``; ``benchmarks/bench_*.py`` in the repository run them as scripts. Figures
are ratios and medians of repeated runs, since the machines they run on are shared.
"""

SUITES = ("otf", "restore")
