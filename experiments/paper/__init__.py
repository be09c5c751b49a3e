"""The paper reproduction: :mod:`.reproduce_paper` (``wedge-env reproduce``: figures and table)
and :mod:`.radau_reference` (the stiff-solver reference runs the tests and ``bench_sim`` use)."""
