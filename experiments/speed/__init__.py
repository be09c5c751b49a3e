"""Speed benchmarks, one script each (``python -m experiments.speed.<name>``): ``bench_sim``
(the integrator against Radau), ``bench_env`` (single and vector env steps), ``bench_mpc`` (QP
solve times), ``bench_agents`` (policy inference), ``bench_import``, ``bench_render``,
``bench_rl`` (training throughput) and ``executor_speed`` (the benchmark per executor).
Each prints its table; with ``--speed-csv`` it rewrites its own rows of
``docs/results/speed.csv`` (:mod:`.speed_csv`).
"""
