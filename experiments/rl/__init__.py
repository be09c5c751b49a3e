"""RL result tools: :mod:`.sweep` (``wedge-env sweep``: PPO over seeds x a hyperparameter grid)
and :mod:`.rl_results` (collect, ship, report and plot trained runs)."""
