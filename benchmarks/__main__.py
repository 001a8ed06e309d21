"""``python -m benchmarks``: the benchmark suite (:mod:`benchmarks.run`); ``python -m benchmarks
geology ...``: the SPE10 benchmark (:mod:`benchmarks.bench_geology`); ``python -m benchmarks fields
...``: the field models (:mod:`benchmarks.bench_fields`); ``python -m benchmarks peers ...``: the
finite-element peers (:mod:`benchmarks.bench_peers`); ``python -m benchmarks support ...``: the
schemes' error over eta and the default path at 1e6 (:mod:`benchmarks.bench_support`)."""

import sys

if sys.argv[1:2] == ["geology"]:
    from benchmarks.bench_geology import main

    raise SystemExit(main(sys.argv[2:]))

if sys.argv[1:2] == ["fields"]:
    from benchmarks.bench_fields import main

    raise SystemExit(main(sys.argv[2:]))

if sys.argv[1:2] == ["peers"]:
    from benchmarks.bench_peers import main

    raise SystemExit(main(sys.argv[2:]))

if sys.argv[1:2] == ["support"]:
    from benchmarks.bench_support import main

    raise SystemExit(main(sys.argv[2:]))

from benchmarks.run import main

raise SystemExit(main())
