"""The controller benchmark: every controller of :mod:`experiments.controllers` on identical
seeded episodes of every scenario.

:mod:`.scenarios` (plants, nominal models, sensor settings), :mod:`.presets` (what to run),
:mod:`.runner` (tasks of seeded episodes), :mod:`.executors` (serial / process / ray, also used
by :mod:`experiments.rl.sweep`), :mod:`.run_folder` (atomic outputs, resume), :mod:`.report`
(aggregates, tables, CSV), :mod:`.plots`, :mod:`.provenance` (versions, git commit) and
:mod:`.main`, which runs them and is ``wedge-env benchmark``.
"""
