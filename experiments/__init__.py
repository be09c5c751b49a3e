"""Experiments on the wedge clutch: ``cli`` (the ``wedge-env`` command), ``controllers`` (the
registry and every composite controller), ``benchmark`` (the controller benchmark), ``speed``
(speed benchmarks), ``paper`` (the paper reproduction), ``rl`` (RL sweeps and results) and
``readme_tables`` (the generated tables of the README and docs)."""
