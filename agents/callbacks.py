"""Training callbacks: VecNormalize statistics beside the best model, tracking-RMSE log."""

from __future__ import annotations

import csv
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from .envs import find_vec_normalize
from .evaluate import rollout_batch, summarize

VECNORM_NAME = "vecnormalize.pkl"


class SaveVecNormalizeCallback(BaseCallback):
    """Saves the training ``VecNormalize`` statistics to ``save_dir/vecnormalize.pkl``.

    Use as ``EvalCallback(callback_on_new_best=...)``: it runs right after EvalCallback wrote
    ``best_model.zip``, so the model and its statistics always belong together.
    """

    def __init__(self, save_dir: str | Path, verbose: int = 0) -> None:
        super().__init__(verbose)
        self.save_dir = Path(save_dir)

    def _on_step(self) -> bool:
        self.save_dir.mkdir(parents=True, exist_ok=True)
        find_vec_normalize(self.model.get_env()).save(str(self.save_dir / VECNORM_NAME))
        return True


class TrackingEvalCallback(BaseCallback):
    """Scores the deterministic policy on fixed held-out seeds with the TASK.md metrics.

    Use as ``EvalCallback(callback_after_eval=...)``. Appends a row (timesteps, wall time since
    training start, rmse_pct mean/max, terminations) to ``log_path`` (CSV) and keeps the model
    with the lowest mean rmse_pct among those without terminations in ``best_dir``.
    """

    FIELDS = (
        "timesteps",
        "wall_s",
        "rmse_pct_mean",
        "rmse_pct_max",
        "self_lock",
        "overload",
        "success_rate",
    )

    def __init__(
        self,
        env_id: str,
        seeds: Sequence[int],
        frame_stack: int,
        log_path: str | Path,
        best_dir: str | Path,
        env_kwargs: dict[str, Any] | None = None,
        t_start: float | None = None,
        verbose: int = 1,
        prior=None,
    ) -> None:
        super().__init__(verbose)
        self.env_id = env_id
        self.seeds = list(seeds)
        self.frame_stack = int(frame_stack)
        self.log_path = Path(log_path)
        self.best_dir = Path(best_dir)
        self.env_kwargs = dict(env_kwargs or {})
        self.t_start = time.perf_counter() if t_start is None else t_start
        self.best = np.inf
        self.prior = prior
        self.history: list[dict[str, Any]] = []

    def _on_step(self) -> bool:
        vn = find_vec_normalize(self.model.get_env())
        model = self.model

        def policy(x: np.ndarray) -> np.ndarray:
            return model.predict(x.astype(np.float32), deterministic=True)[0]

        metrics = rollout_batch(
            self.env_id,
            self.seeds,
            policy,
            vn.normalize_obs,
            self.frame_stack,
            self.env_kwargs,
            self.prior,
        )
        s = summarize(metrics)
        row = {"timesteps": self.num_timesteps, "wall_s": time.perf_counter() - self.t_start}
        row.update({k: s[k] for k in self.FIELDS[2:]})
        self.history.append(row)
        new = not self.log_path.exists()
        with open(self.log_path, "a", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=self.FIELDS)
            if new:
                w.writeheader()
            w.writerow(row)
        for k in self.FIELDS[2:]:
            self.logger.record(f"tracking/{k}", row[k])
        terminated = s["self_lock"] + s["overload"]
        score = s["rmse_pct_mean"] + 1000.0 * terminated
        if score < self.best:
            self.best = score
            self.best_dir.mkdir(parents=True, exist_ok=True)
            model.save(str(self.best_dir / "model.zip"))
            vn.save(str(self.best_dir / VECNORM_NAME))
        if self.verbose:
            print(
                f"[tracking] t={row['wall_s']:.0f}s steps={self.num_timesteps} "
                f"rmse_pct mean={s['rmse_pct_mean']:.2f} max={s['rmse_pct_max']:.2f} "
                f"self_lock={s['self_lock']} overload={s['overload']}",
                flush=True,
            )
        return True
