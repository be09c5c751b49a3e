"""A learnable design of the clamp-force task for RL from scratch (prototype, issue 10).

:class:`LearnableVecEnv` is an SB3 ``VecEnv`` over the native vector env of a registered id
(``wedge_env.vector_env.WedgeClutchVectorEnv``). It changes how the task is PRESENTED to the
agent, not what is measured (the plant still integrates exactly at 1 ms, the RMSE of TASK.md is
computed from the 1 ms force as before, and the force sensor keeps its noise):

- decision period ``repeat`` x 1 ms (action repeat, default 5 ms): the current is held for
  ``repeat`` plant steps;
- observation (:data:`FEATURES`): the force averaged over the decision period (a sensor filter:
  the 20 N noise drops by sqrt(repeat)), the tracking error over 1 kN, its change per decision,
  its integral, motor angle and speed, the last action, the reference and its preview as
  differences to the reference now, and the episode time;
- reward per decision: ``-min(mean over the 1 ms steps of (|e| + e^2), cost_clip)
  - w_rate (u - u_prev)^2`` with ``e = (F_n - F_ref) / max(F_final, 500 N)`` as in the env (|e|
  keeps a gradient near zero error); on termination ``cost_clip`` x the decisions left is
  subtracted (bounded by ``cost_clip`` x decisions per episode; a crash never pays);
- optional curriculum: a fraction ``p_contact`` of the training episodes starts at contact.

Nothing in it uses plant parameters: the policy sees only sensor-derived terms and the
reference. The per-step |e| comes from the env's own reward (``w_track=1``, no clip, no other
terms: ``r = -e^2``), the force and motor terms from the env's sensor observation.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices

import wedge_env  # noqa: F401  (registers the ids)
from wedge_env.metrics import EpisodeMetrics, episode_metrics
from wedge_env.vector_env import WedgeClutchVectorEnv

#: observation entries of :class:`LearnableVecEnv`
FEATURES = (
    "F_avg/5kN",
    "e/1kN",
    "de/1kN",
    "int_e/(1kN s)",
    "theta_m/20rad",
    "omega_m/200rad/s",
    "u_prev",
    "F_ref/5kN",
    "dF_ref+5ms/1kN",
    "dF_ref+10ms/1kN",
    "dF_ref+20ms/1kN",
    "dF_ref+50ms/1kN",
    "t/1.5s",
)
#: motor angle [rad] at which the fill potential saturates (a round scale below the contact
#: angles of 18-30 rad, not a plant-derived gain)
FILL_ANGLE = 15.0
#: integral of the error is clipped to this [kN s]
INT_CLIP = 0.5
#: reward kwargs the wrapper sets on the base env (the per-step e^2, nothing else)
_BASE_REWARD = {
    "w_track": 1.0,
    "w_current": 0.0,
    "w_rate": 0.0,
    "reward_clip": 1e30,
    "termination_penalty": 0.0,
}


class LearnableVecEnv(VecEnv):
    """SB3 ``VecEnv`` of ``n_envs`` episodes of ``env_id`` in the learnable design.

    Args:
        env_id: a registered wedge-clutch id (its kwargs are the base).
        n_envs: number of envs.
        env_kwargs: extra base-env kwargs (e.g. ``sensor_noise=20.0``); reward kwargs are set
            by the wrapper.
        repeat: plant steps (1 ms) per decision.
        cost_clip: per-decision cost clip (reward units).
        w_rate: weight of the squared action change per decision.
        p_contact: fraction of episodes started at rest at contact (curriculum; 0 = home).
        fill_force, w_pre: reward only: before ``t_fill`` (where ``F_ref = 0``) the per-step
            cost is ``w_pre min(|F_n - fill_force| / fill_force, 1)`` (be at contact with a
            light preload when the reference starts); 0 = off (the |e| + e^2 cost throughout).
        w_fill: weight of the potential-based shaping ``gamma Phi(s') - Phi(s)`` with
            ``Phi = w_fill min(max(theta_m, 0) / FILL_ANGLE, 1)`` (progress of the fill; a
            potential, so the optimal policy is unchanged); 0 = off.
        gamma: the discount of the shaping (the agent's gamma).
        record: keep the 1 ms force and current of every env's FIRST episode (evaluation).
    """

    def __init__(
        self,
        env_id: str,
        n_envs: int,
        env_kwargs: dict[str, Any] | None = None,
        repeat: int = 5,
        cost_clip: float = 2.0,
        w_rate: float = 0.01,
        p_contact: float = 0.0,
        w_fill: float = 0.0,
        fill_force: float = 0.0,
        w_pre: float = 1.0,
        gamma: float = 0.97,
        record: bool = False,
    ) -> None:
        if int(repeat) < 1:
            raise ValueError(f"repeat must be >= 1, got {repeat!r}")
        if not 0.0 <= float(p_contact) <= 1.0:
            raise ValueError(f"p_contact must be in [0, 1], got {p_contact!r}")
        spec = gym.spec(env_id)
        kwargs = dict(spec.kwargs)
        kwargs.update(env_kwargs or {})
        kwargs.update(_BASE_REWARD)
        self.base = WedgeClutchVectorEnv(
            num_envs=int(n_envs),
            max_episode_steps=spec.max_episode_steps,
            autoreset_mode=AutoresetMode.DISABLED,
            full_info=bool(record),
            **kwargs,
        )
        n = self.base.num_envs
        self.repeat = int(repeat)
        self.cost_clip = float(cost_clip)
        self.w_rate = float(w_rate)
        self.p_contact = float(p_contact)
        self.w_fill = float(w_fill)
        if float(fill_force) < 0 or float(w_pre) < 0:
            raise ValueError(f"fill_force and w_pre must be >= 0, got {fill_force}, {w_pre}")
        self.fill_force = float(fill_force)
        self.w_pre = float(w_pre)
        self._t_fill = np.zeros(n_envs)
        self._inv_scale = np.ones(n_envs)
        self.gamma = float(gamma)
        self.record = bool(record)
        self.dt = self.base.control_dt
        self.n_plant = self.base.max_episode_steps
        self.n_decisions = -(-self.n_plant // self.repeat)
        self.render_mode = None
        obs_space = gym.spaces.Box(-np.inf, np.inf, (len(FEATURES),), np.float32)
        super().__init__(n, obs_space, self.base.single_action_space)
        self._rng = np.random.default_rng(0)
        self._seed: int | None = None
        self._actions: np.ndarray | None = None
        self._k = np.zeros(n, dtype=np.intp)  # plant steps into the episode
        self._e_prev = np.zeros(n)
        self._int = np.zeros(n)
        self._u = np.zeros(n)
        self._last_raw = np.zeros((n, self.base.single_observation_space.shape[0]))
        self.records: list[dict[str, list]] = []
        self.first_refs: list[Any] = []
        self.first_term = [""] * n

    # ------------------------------------------------------------------ episodes
    def _start(self, idx: np.ndarray, raw: np.ndarray) -> None:
        for i in idx.tolist():
            ref = self.base.references[i]
            self._t_fill[i] = float(ref.t_fill)
            self._inv_scale[i] = 1.0 / max(float(ref.F_final), 500.0)
        self._k[idx] = 0
        self._e_prev[idx] = 0.0
        self._int[idx] = 0.0
        self._u[idx] = 0.0
        self._last_raw[idx] = raw[idx]

    def _reset_mask(self, mask: np.ndarray) -> np.ndarray:
        """Reset the envs of ``mask`` (home, or contact with probability ``p_contact``)."""
        obs = None
        if self.p_contact > 0:
            contact = mask & (self._rng.random(self.num_envs) < self.p_contact)
            for sub, start in ((contact, "contact"), (mask & ~contact, "home")):
                if sub.any():
                    o, _ = self.base.reset(options={"reset_mask": sub, "start": start})
                    obs = o if obs is None else np.where(sub[:, None], o, obs)
        else:
            obs, _ = self.base.reset(options={"reset_mask": mask})
        return obs

    def reset(self) -> np.ndarray:
        n = self.num_envs
        if self._seed is not None:
            self._rng = np.random.default_rng(self._seed + 7_777_777)
        raw, info = self.base.reset(seed=self._seed)
        self._seed = None
        if self.p_contact > 0:
            raw = self._reset_mask(np.ones(n, dtype=bool))
        idx = np.arange(n)
        self._start(idx, raw)
        if self.record:
            self.records = [{"t": [], "F": [], "I": []} for _ in range(n)]
            self.first_refs = list(self.base.references)
            self.first_term = [""] * n
            self._recording = np.ones(n, dtype=bool)
        f = raw[:, 0] * 5000.0
        obs = self._features(idx, raw, f)
        self._phi_prev = self._phi(obs)
        return obs

    def _phi(self, obs: np.ndarray) -> np.ndarray:
        """Fill potential of observation rows (``theta_m`` is entry 4, over 20 rad)."""
        theta = obs[:, 4].astype(float) * 20.0
        return self.w_fill * np.clip(theta / FILL_ANGLE, 0.0, 1.0)

    # ------------------------------------------------------------------ features
    def _features(self, idx: np.ndarray, raw: np.ndarray, f_avg: np.ndarray) -> np.ndarray:
        """Observation rows of envs ``idx`` (all by default) from the last raw sensor obs and
        the decision-averaged measured force [N]; updates the error memory of ``idx``."""
        n = self.num_envs
        out = np.zeros((n, len(FEATURES)), np.float32)
        r = raw[idx]
        ref = r[:, 4] * 5000.0
        e = (ref - f_avg[idx]) / 1000.0
        t = self._k[idx] * self.dt
        out[idx, 0] = f_avg[idx] / 5000.0
        out[idx, 1] = e
        out[idx, 2] = e - self._e_prev[idx]
        out[idx, 3] = self._int[idx]
        out[idx, 4] = r[:, 1]
        out[idx, 5] = r[:, 2]
        out[idx, 6] = r[:, 3]
        out[idx, 7] = r[:, 4]
        out[idx, 8:12] = (r[:, 5:9] - r[:, 4:5]) * 5.0
        out[idx, 12] = t / 1.5
        self._e_prev[idx] = e
        return out

    # ------------------------------------------------------------------ step
    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions, dtype=np.float64).reshape(self.num_envs)

    def step_wait(self):
        if self._actions is None:
            raise RuntimeError("step_wait() without step_async()")
        n = self.num_envs
        a = np.clip(self._actions, -1.0, 1.0)
        self._actions = None
        cost = np.zeros(n)
        fsum = np.zeros(n)
        cnt = np.zeros(n)
        ended = np.zeros(n, dtype=bool)  # the decision's episode ended (in this decision)
        term = np.zeros(n, dtype=bool)
        trunc = np.zeros(n, dtype=bool)
        terminal_obs = [None] * n
        new = np.zeros(n, dtype=bool)  # reset inside this decision: now in a new episode
        fsum_new = np.zeros(n)
        cnt_new = np.zeros(n)
        k_end = np.zeros(n)
        for _ in range(self.repeat):
            act = np.where(ended, 0.0, a)[:, None].astype(np.float32)
            raw, r, te, tr, info = self.base.step(act)
            live = ~ended
            e2 = -np.asarray(r, dtype=float)
            c = np.sqrt(e2) + e2
            if self.fill_force > 0:
                # before t_fill (F_ref = 0, so F_n = |e| / inv_scale): a preload target
                pre = (self._k + 1) * self.dt < self._t_fill - 1e-12
                f_true = np.sqrt(e2) / self._inv_scale
                miss = np.abs(f_true - self.fill_force) / self.fill_force
                c_pre = self.w_pre * np.minimum(miss, 1.0)
                c = np.where(pre, c_pre, c)
            cost += np.where(live, c, 0.0)
            fm = raw[:, 0] * 5000.0
            fsum += np.where(live, fm, 0.0)
            cnt += live
            fsum_new += np.where(new, fm, 0.0)
            cnt_new += new
            self._k += 1
            if self.record:
                rec = self._recording
                for i in np.flatnonzero(rec).tolist():
                    self.records[i]["t"].append(float(info["t"][i]))
                    self.records[i]["F"].append(float(info["F_n"][i]))
                    self.records[i]["I"].append(float(info["current"][i]))
            stop = te | tr
            if stop.any():
                if self.record:
                    for i in np.flatnonzero(stop & self._recording).tolist():
                        if te[i]:
                            self.first_term[i] = str(info["termination"][i])
                        self._recording[i] = False
                first = stop & live
                idx = np.flatnonzero(first)
                if idx.size:
                    self._int[idx] += (
                        (raw[idx, 4] * 5000.0 - fsum[idx] / cnt[idx]) / 1000.0 * cnt[idx] * self.dt
                    )
                    feats = self._features(idx, raw, fsum / np.maximum(cnt, 1))
                    for i in idx.tolist():
                        terminal_obs[i] = feats[i].copy()
                    term |= te & live
                    trunc |= tr & ~te & live
                    ended |= first
                    k_end[idx] = self._k[idx]
                    self._last_raw[idx] = raw[idx]
                # (an env ended twice in one decision is reset again; rare, kept simple)
                raw2 = self._reset_mask(stop)
                raw = np.where(stop[:, None], raw2, raw)
                self._start(np.flatnonzero(stop), raw)
                new |= stop
                fsum_new[stop] = 0.0
                cnt_new[stop] = 0.0
            self._last_raw[~stop] = raw[~stop]
        raw = self._last_raw
        live_end = ~ended
        f_avg = np.where(live_end, fsum / np.maximum(cnt, 1), fsum_new / np.maximum(cnt_new, 1))
        # envs reset with no step of the new episode yet: their reset force
        f_avg = np.where(new & (cnt_new == 0), raw[:, 0] * 5000.0, f_avg)
        idx_live = np.flatnonzero(live_end)
        e_live = (raw[idx_live, 4] * 5000.0 - f_avg[idx_live]) / 1000.0
        self._int[idx_live] = np.clip(
            self._int[idx_live] + e_live * cnt[idx_live] * self.dt, -INT_CLIP, INT_CLIP
        )
        obs = self._features(np.arange(n), raw, f_avg)
        if self.w_fill > 0:
            phi_next = self._phi(obs)
            for i in np.flatnonzero(trunc).tolist():
                phi_next[i] = self._phi(terminal_obs[i][None])[0]
            phi_next[term] = 0.0
            shaping = self.gamma * phi_next - self._phi_prev
            self._phi_prev = self._phi(obs)
        else:
            shaping = 0.0
        mean_cost = cost / np.maximum(cnt, 1)
        reward = -np.minimum(mean_cost, self.cost_clip) - self.w_rate * (a - self._u) ** 2
        reward = reward + shaping
        self._u = np.where(live_end, a, 0.0)
        if term.any():
            left = np.maximum(self.n_plant - k_end, 0) / self.repeat
            reward = np.where(term, reward - self.cost_clip * left, reward)
        infos: list[dict[str, Any]] = [{} for _ in range(n)]
        for i in np.flatnonzero(ended).tolist():
            infos[i]["terminal_observation"] = terminal_obs[i]
            infos[i]["TimeLimit.truncated"] = bool(trunc[i])
        return obs, reward.astype(np.float32), ended, infos

    # ------------------------------------------------------------------ SB3 boilerplate
    def close(self) -> None:
        self.base.close()

    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        self._seed = None if seed is None else int(seed)
        return [None if seed is None else int(seed) + i for i in range(self.num_envs)]

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return [getattr(self, attr_name) for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        setattr(self, attr_name, value)

    def env_method(self, method_name: str, *args, indices: VecEnvIndices = None, **kw):
        return [getattr(self, method_name)(*args, **kw) for _ in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]

    def get_images(self):
        return [None] * self.num_envs

    def metrics(self) -> list[EpisodeMetrics]:
        """TASK.md metrics of every env's first episode (``record=True``)."""
        if not self.record:
            raise ValueError("metrics() needs record=True")
        out = []
        for i, rec in enumerate(self.records):
            out.append(
                episode_metrics(
                    np.asarray(rec["t"]),
                    np.asarray(rec["F"]),
                    np.asarray(rec["I"]),
                    self.first_refs[i],
                    self.base.episode_seconds,
                    self.first_term[i],
                )
            )
        return out


# ----------------------------------------------------------------------------- numpy policy
class LearnableController:
    """A from-scratch policy of the learnable design as a ``wedge_env.rollout.Controller`` on the
    plain env (1 ms steps): it holds each action for ``repeat`` steps and builds the
    :data:`FEATURES` from the env's sensor observation and ``info["t"]`` exactly as
    :class:`LearnableVecEnv` does; the actor is a numpy MLP (no torch, no pickle).

    Args:
        weights, biases: the actor's layers (hidden layers with ``activation``, last = mean).
        obs_mean, obs_var: the observation normalisation (``VecNormalize``), clipped to
            ``clip_obs``.
        repeat: plant steps per decision.
    """

    def __init__(
        self,
        weights: Sequence[np.ndarray],
        biases: Sequence[np.ndarray],
        obs_mean: np.ndarray,
        obs_var: np.ndarray,
        repeat: int,
        clip_obs: float = 10.0,
        activation: str = "tanh",
        meta: dict[str, Any] | None = None,
    ) -> None:
        if activation != "tanh":
            raise ValueError(f"activation must be 'tanh', got {activation!r}")
        self.weights = [np.asarray(w, dtype=float) for w in weights]
        self.biases = [np.asarray(b, dtype=float) for b in biases]
        self.obs_mean = np.asarray(obs_mean, dtype=float)
        self.obs_std = np.sqrt(np.asarray(obs_var, dtype=float) + 1e-8)
        if self.obs_mean.shape != (len(FEATURES),) or self.weights[0].shape[1] != len(FEATURES):
            raise ValueError(f"policy input must have {len(FEATURES)} entries")
        self.repeat = int(repeat)
        self.clip_obs = float(clip_obs)
        self.meta = dict(meta or {})
        self.env_id = self.meta.get("env_id")
        self.reset()

    def reset(self, seed: int | None = None) -> None:
        self._k = 0
        self._fsum = 0.0
        self._cnt = 0
        self._e_prev = 0.0
        self._int = 0.0
        self._a = 0.0

    def features(self, obs: np.ndarray, f_avg: float, t: float) -> np.ndarray:
        """The :data:`FEATURES` row (float32 rounding as in the vector env)."""
        r = np.asarray(obs, dtype=np.float32)
        ref = float(r[4]) * 5000.0
        e = (ref - f_avg) / 1000.0
        out = np.zeros(len(FEATURES), np.float32)
        out[0] = f_avg / 5000.0
        out[1] = e
        out[2] = e - self._e_prev
        out[3] = self._int
        out[4:8] = r[1:5]
        out[8:12] = (r[5:9] - r[4:5]) * 5.0
        out[12] = t / 1.5
        self._e_prev = e
        return out

    def mean_action(self, x: np.ndarray) -> float:
        z = np.clip((x - self.obs_mean) / self.obs_std, -self.clip_obs, self.clip_obs)
        h = z
        for w, b in zip(self.weights[:-1], self.biases[:-1], strict=True):
            h = np.tanh(w @ h + b)
        return float(np.clip(self.weights[-1] @ h + self.biases[-1], -1.0, 1.0)[0])

    def act(self, observation: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        f_meas = float(np.float32(observation[0])) * 5000.0
        if self._k > 0:
            self._fsum += f_meas
            self._cnt += 1
        if self._k % self.repeat == 0:
            dt = 1e-3
            if self._k == 0:
                f_avg = f_meas
            else:
                f_avg = self._fsum / self._cnt
                e = (float(np.float32(observation[4])) * 5000.0 - f_avg) / 1000.0
                self._int = float(np.clip(self._int + e * self._cnt * dt, -INT_CLIP, INT_CLIP))
            self._fsum, self._cnt = 0.0, 0
            self._a = self.mean_action(self.features(observation, f_avg, self._k * dt))
        self._k += 1
        return np.array([self._a], dtype=np.float32)


#: where the shipped policies of this design live (one sub-directory per env id)
LEARNABLE_ROOT = Path(__file__).with_name("policies") / "learnable"


def export_policy(model, obs_rms, out: str | Path, meta: dict[str, Any]) -> Path:
    """Write an SB3 PPO model's actor and the normalisation as ``policy.json`` + ``policy.npz``
    (plain arrays: :func:`load_controller` reads them without pickle)."""
    import torch

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    layers = [m for m in model.policy.mlp_extractor.policy_net if isinstance(m, torch.nn.Linear)]
    layers.append(model.policy.action_net)
    arrays: dict[str, np.ndarray] = {}
    for j, lin in enumerate(layers):
        arrays[f"W{j}"] = lin.weight.detach().cpu().numpy().astype(np.float64)
        arrays[f"b{j}"] = lin.bias.detach().cpu().numpy().astype(np.float64)
    arrays["obs_mean"] = np.asarray(obs_rms.mean, dtype=np.float64)
    arrays["obs_var"] = np.asarray(obs_rms.var, dtype=np.float64)
    np.savez(out / "policy.npz", **arrays)
    full = {"format": "learnable-v1", "features": list(FEATURES), "n_layers": len(layers), **meta}
    (out / "policy.json").write_text(json.dumps(full, indent=1, default=str) + "\n")
    return out


def load_controller(source: str | Path) -> LearnableController:
    """A shipped policy (``"WedgeClutch-v0"`` -> :data:`LEARNABLE_ROOT`/id) or a directory."""
    path = Path(source)
    if not path.is_dir():
        path = LEARNABLE_ROOT / str(source)
    js, npz = path / "policy.json", path / "policy.npz"
    for f in (js, npz):
        if not f.is_file():
            raise FileNotFoundError(f"no policy file {f}")
    try:
        meta = json.loads(js.read_text())
        with np.load(npz, allow_pickle=False) as data:
            arrays = {k: np.asarray(data[k], dtype=float) for k in data.files}
        n = int(meta["n_layers"])
        weights = [arrays[f"W{j}"] for j in range(n)]
        biases = [arrays[f"b{j}"] for j in range(n)]
        if meta.get("features") != list(FEATURES):
            raise ValueError("features differ from agents.learnable.FEATURES")
        if not all(np.all(np.isfinite(a)) for a in arrays.values()):
            raise ValueError("non-finite array")
        return LearnableController(
            weights,
            biases,
            arrays["obs_mean"],
            arrays["obs_var"],
            repeat=int(meta["design"]["repeat"]),
            meta=meta,
        )
    except (KeyError, ValueError, TypeError, OSError) as exc:
        raise ValueError(f"corrupt policy in {path}: {exc}") from exc


def shipped() -> list[str]:
    """Env ids with a shipped policy of this design."""
    if not LEARNABLE_ROOT.is_dir():
        return []
    return sorted(p.name for p in LEARNABLE_ROOT.iterdir() if (p / "policy.json").is_file())


def evaluate_shipped(
    ctrl: LearnableController, seed0: int, n: int = 20, env_id: str | None = None
) -> list[EpisodeMetrics]:
    """TASK.md metrics of ``ctrl`` (numpy actor, deterministic) on seeds ``seed0 .. +n-1`` in
    the vector design, env kwargs and design as recorded in its metadata."""
    meta = ctrl.meta
    design = {k: meta["design"][k] for k in ("repeat", "cost_clip", "w_rate")}
    venv = LearnableVecEnv(
        env_id or meta["env_id"], n, env_kwargs=meta.get("env_kwargs"), record=True, **design
    )
    venv.seed(seed0)
    obs = venv.reset()
    for _ in range(venv.n_decisions):
        z = np.clip((obs - ctrl.obs_mean) / ctrl.obs_std, -ctrl.clip_obs, ctrl.clip_obs)
        h = z.T
        for w, b in zip(ctrl.weights[:-1], ctrl.biases[:-1], strict=True):
            h = np.tanh(w @ h + b[:, None])
        act = np.clip(ctrl.weights[-1] @ h + ctrl.biases[-1][:, None], -1.0, 1.0)[0]
        venv.step_async(act)
        obs, _, _, _ = venv.step_wait()
    return venv.metrics()
