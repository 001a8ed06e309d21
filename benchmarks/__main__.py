"""``python -m benchmarks``: the benchmark suite, see :mod:`benchmarks.run`."""

from benchmarks.run import main

raise SystemExit(main())
