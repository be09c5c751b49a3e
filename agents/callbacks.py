"""Training callbacks: checkpoints of the best models, the tracking-RMSE log.

Both work for on- and off-policy algorithms (they run inside ``EvalCallback``, which counts env
steps, not rollouts) and for recurrent policies (the LSTM state is carried per episode).
"""

from __future__ import annotations

import csv
import io
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from wedge_env.atomic import write_text

from .checkpoint import save_checkpoint
from .envs import find_vec_normalize, native_available
from .evaluate import rollout_policy, summarize


class SaveCheckpointCallback(BaseCallback):
    """Saves the model and its ``VecNormalize`` statistics as one checkpoint directory.

    Use as ``EvalCallback(callback_on_new_best=...)`` (with ``best_model_save_path=None``): the
    weights and the statistics are written together, atomically (:mod:`agents.checkpoint`).
    """

    def __init__(self, save_dir: str | Path, algo: str = "ppo", verbose: int = 0) -> None:
        super().__init__(verbose)
        self.save_dir = Path(save_dir)
        self.algo = algo

    def _on_step(self) -> bool:
        vn = find_vec_normalize(self.model.get_env())
        save_checkpoint(self.model, vn, self.save_dir, self.algo)
        return True


def batch_policy(model, n_episodes: int):
    """``policy(obs, idx)`` for :func:`agents.evaluate.rollout_policy`: the model's deterministic
    action; for a recurrent policy with the LSTM state of episode ``idx[j]`` carried along."""
    from .privileged import pad

    if not hasattr(model.policy, "lstm_actor"):
        return lambda x, idx: model.predict(pad(model, x.astype(np.float32)), deterministic=True)[0]
    state: list[Any] = [None]
    started = np.zeros(n_episodes, dtype=bool)

    def recurrent(x: np.ndarray, idx: np.ndarray) -> np.ndarray:
        idx = np.asarray(idx)
        sub = None if state[0] is None else tuple(s[:, idx] for s in state[0])
        action, new = model.predict(
            x.astype(np.float32), state=sub, episode_start=~started[idx], deterministic=True
        )
        if state[0] is None:
            state[0] = tuple(np.zeros((s.shape[0], n_episodes, *s.shape[2:])) for s in new)
        for full, part in zip(state[0], new, strict=True):
            full[:, idx] = part
        started[idx] = True
        return action

    return recurrent


class TrackingEvalCallback(BaseCallback):
    """Scores the deterministic policy on fixed validation seeds with the docs/task.md metrics.

    Use as ``EvalCallback(callback_after_eval=...)``. Adds a row (timesteps, wall time since
    training start, rmse_pct mean/max, terminations on the validation ``seeds``) to ``log_path``
    (CSV, rewritten atomically) and keeps the checkpoint with the lowest mean rmse_pct among those
    without terminations in ``best_dir``. With ``curve_seeds`` (the curve block of
    :mod:`agents.seeds`; the CSV columns keep their old ``heldout_`` names) each row also gets
    their numbers, for the learning curve only: they never choose a checkpoint. Seeds of the test
    block are refused (ValueError): no training reads it.
    ``plant_steps`` = timesteps x ``decision_steps`` (1 ms plant steps per env step).
    """

    FIELDS = (
        "timesteps",
        "wall_s",
        "rmse_pct_mean",
        "rmse_pct_max",
        "self_lock",
        "overload",
        "success_rate",
        "plant_steps",
        "heldout_rmse_pct_mean",
        "heldout_rmse_pct_max",
        "heldout_terminations",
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
        algo: str = "ppo",
        curve_seeds: Sequence[int] = (),
        decision_steps: int = 1,
    ) -> None:
        super().__init__(verbose)
        from .seeds import SEEDS

        for name, given in (("seeds", seeds), ("curve_seeds", curve_seeds)):
            for s in given:
                if SEEDS.block_of(int(s)).use not in ("validation" if name == "seeds" else "curve"):
                    raise ValueError(
                        f"{name}: seed {s} is in the {SEEDS.block_of(int(s)).name} block"
                    )
        self.curve_seeds = list(curve_seeds)
        self.decision_steps = int(decision_steps)
        self.env_id = env_id
        self.seeds = list(seeds)
        self.frame_stack = int(frame_stack)
        self.log_path = Path(log_path)
        self.best_dir = Path(best_dir)
        self.env_kwargs = dict(env_kwargs or {})
        self.t_start = time.perf_counter() if t_start is None else t_start
        self.best = np.inf
        self.prior = prior
        self.algo = algo
        self.history: list[dict[str, Any]] = []

    def _on_step(self) -> bool:
        vn = find_vec_normalize(self.model.get_env())
        model = self.model
        s = summarize(self._rollout(model, vn, self.seeds))
        row = {"timesteps": self.num_timesteps, "wall_s": time.perf_counter() - self.t_start}
        row.update({k: s[k] for k in self.FIELDS[2:7]})
        row["plant_steps"] = self.num_timesteps * self.decision_steps
        row.update(self._curve(model, vn))
        self.history.append(row)
        self._write_log()
        for k in self.FIELDS[2:]:
            self.logger.record(f"tracking/{k}", row[k])
        terminated = s["self_lock"] + s["overload"]
        score = s["rmse_pct_mean"] + 1000.0 * terminated
        if score < self.best:
            self.best = score
            save_checkpoint(model, vn, self.best_dir, self.algo)
        if self.verbose:
            print(
                f"[tracking] t={row['wall_s']:.0f}s steps={self.num_timesteps} "
                f"rmse_pct mean={s['rmse_pct_mean']:.2f} max={s['rmse_pct_max']:.2f} "
                f"self_lock={s['self_lock']} overload={s['overload']}",
                flush=True,
            )
        return True

    def _rollout(self, model, vn, seeds: Sequence[int]):
        """Deterministic episodes on ``seeds``: on the native vector env where nothing but the
        observation is needed (no frame stack, no prior), else one single env each."""
        native = self.frame_stack == 1 and self.prior is None and native_available()
        return rollout_policy(
            self.env_id,
            seeds,
            batch_policy(model, len(seeds)),
            vn.normalize_obs,
            self.frame_stack,
            self.env_kwargs,
            self.prior,
            native,
        )

    def _curve(self, model, vn) -> dict[str, Any]:
        """Curve-block numbers for the learning curve only (never used to choose a checkpoint)."""
        if not self.curve_seeds:
            return {k: "" for k in self.FIELDS[8:]}
        h = summarize(self._rollout(model, vn, self.curve_seeds))
        return {
            "heldout_rmse_pct_mean": h["rmse_pct_mean"],
            "heldout_rmse_pct_max": h["rmse_pct_max"],
            "heldout_terminations": h["self_lock"] + h["overload"],
        }

    def _write_log(self) -> None:
        """The whole history as CSV, replaced atomically (never half a row)."""
        buf = io.StringIO()
        w = csv.DictWriter(buf, fieldnames=self.FIELDS, lineterminator="\n")
        w.writeheader()
        w.writerows(self.history)
        write_text(self.log_path, buf.getvalue())
