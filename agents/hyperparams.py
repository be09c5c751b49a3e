"""PPO hyperparameters in the rl-zoo style: one YAML entry per env id, overridable by ``key=value``.

Values that name Python objects are parsed by a small whitelist (:func:`parse_python_literal`),
never ``eval``: ``policy_kwargs`` may be a YAML mapping or a string such as
``"dict(log_std_init=-1.5, net_arch=[64, 64], activation_fn=nn.Tanh)"``;
``learning_rate`` and ``clip_range`` may be a number or ``"lin_<value>"`` (linear decay to 0).
"""

from __future__ import annotations

import ast
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import yaml

#: the shipped hyperparameter file
DEFAULT_FILE = Path(__file__).with_name("hyperparams") / "ppo.yml"
#: activation names accepted in policy_kwargs (``nn.Tanh``, ``"tanh"``, ...)
ACTIVATIONS = {"tanh": "Tanh", "relu": "ReLU", "elu": "ELU", "leaky_relu": "LeakyReLU"}
#: keys that are ours (not PPO arguments)
OWN_KEYS = (
    "n_envs",
    "n_timesteps",
    "policy",
    "normalize",
    "frame_stack",
    "env_kwargs",
    "residual",
    "prior",
)
#: PPO constructor arguments settable from the file
PPO_KEYS = (
    "n_steps",
    "batch_size",
    "gamma",
    "gae_lambda",
    "learning_rate",
    "ent_coef",
    "vf_coef",
    "clip_range",
    "clip_range_vf",
    "n_epochs",
    "max_grad_norm",
    "use_sde",
    "sde_sample_freq",
    "target_kl",
    "normalize_advantage",
    "policy_kwargs",
)


def parse_python_literal(text: str) -> Any:
    """Parse ``dict(...)``, lists, numbers, strings, bools and ``nn.<Activation>`` names.

    Activations come back as their lower-case key of :data:`ACTIVATIONS` (``"tanh"``).
    Anything else (calls, attribute access, names) raises ``ValueError``.
    """
    try:
        tree = ast.parse(text.strip(), mode="eval")
    except SyntaxError as exc:
        raise ValueError(f"cannot parse {text!r}: {exc.msg}") from exc
    return _literal(tree.body, text)


def _literal(node: ast.AST, text: str) -> Any:
    if isinstance(node, ast.Constant):
        return node.value
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub | ast.UAdd):
        value = _literal(node.operand, text)
        if not isinstance(value, int | float):
            raise ValueError(f"unary sign on a non-number in {text!r}")
        return -value if isinstance(node.op, ast.USub) else value
    if isinstance(node, ast.List | ast.Tuple):
        return [_literal(e, text) for e in node.elts]
    if isinstance(node, ast.Dict):
        return {
            _literal(k, text): _literal(v, text)
            for k, v in zip(node.keys, node.values, strict=True)
        }
    if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "dict":
        if node.args:
            raise ValueError(f"dict() takes keyword arguments only in {text!r}")
        return {kw.arg: _literal(kw.value, text) for kw in node.keywords}
    if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name):
        if node.value.id == "nn":
            for key, cls in ACTIVATIONS.items():
                if node.attr == cls:
                    return key
    raise ValueError(f"unsupported expression {ast.unparse(node)!r} in {text!r}")


def parse_value(text: str) -> Any:
    """A command-line override value: YAML scalar/list/map, a number, or a Python literal."""
    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError:
        value = text
    if isinstance(value, str):
        try:
            return float(value)
        except ValueError:
            pass
        if "(" in value or value.startswith(("[", "{")):
            return parse_python_literal(value)
    return value


def parse_overrides(items: Sequence[str] | None) -> dict[str, Any]:
    """``["key=value", ...]`` -> dict (values via :func:`parse_value`)."""
    out: dict[str, Any] = {}
    for item in items or ():
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise ValueError(f"hyperparameter override must be key=value, got {item!r}")
        key = key.strip()
        if key not in OWN_KEYS + PPO_KEYS:
            raise ValueError(f"unknown hyperparameter {key!r}; known: {OWN_KEYS + PPO_KEYS}")
        out[key] = parse_value(value)
    return out


def load_hyperparams(
    env_id: str, overrides: dict[str, Any] | None = None, path: str | Path | None = None
) -> dict[str, Any]:
    """The entry of ``env_id`` in the YAML file, with ``overrides`` applied and normalised."""
    path = Path(path) if path is not None else DEFAULT_FILE
    with open(path) as fh:
        table = yaml.safe_load(fh)
    if not isinstance(table, dict) or env_id not in table:
        raise ValueError(f"no hyperparameters for {env_id!r} in {path}")
    hp = dict(table[env_id])
    hp.update(overrides or {})
    unknown = set(hp) - set(OWN_KEYS + PPO_KEYS)
    if unknown:
        raise ValueError(f"unknown hyperparameter(s) {sorted(unknown)} for {env_id!r} in {path}")
    for key in ("policy_kwargs", "normalize", "env_kwargs", "prior"):
        if isinstance(hp.get(key), str):
            hp[key] = parse_python_literal(hp[key])
    if hp.get("normalize") is True:
        hp["normalize"] = {}
    hp.setdefault("policy", "MlpPolicy")
    hp.setdefault("n_envs", 8)
    hp.setdefault("frame_stack", 1)
    hp.setdefault("env_kwargs", {})
    hp.setdefault("normalize", {})
    hp.setdefault("residual", False)
    hp.setdefault("prior", {})
    if not isinstance(hp["prior"], dict):
        raise ValueError(f"prior must be a mapping of prior options, got {hp['prior']!r}")
    return hp


def schedule(value: Any):
    """A number -> itself; ``"lin_x"`` -> SB3 schedule ``progress_remaining * x``."""
    if isinstance(value, str) and value.startswith("lin_"):
        start = float(value[4:])

        def linear(progress_remaining: float) -> float:
            return progress_remaining * start

        return linear
    return float(value)


def ppo_kwargs(hp: dict[str, Any]) -> dict[str, Any]:
    """The PPO constructor arguments of ``hp`` (schedules built, activations as torch classes)."""
    from torch import nn

    kw = {k: hp[k] for k in PPO_KEYS if k in hp}
    for key in ("learning_rate", "clip_range"):
        if key in kw:
            kw[key] = schedule(kw[key])
    pk = dict(kw.get("policy_kwargs") or {})
    act = pk.get("activation_fn")
    if isinstance(act, str):
        if act not in ACTIVATIONS:
            raise ValueError(f"activation_fn must be one of {sorted(ACTIVATIONS)}, got {act!r}")
        pk["activation_fn"] = getattr(nn, ACTIVATIONS[act])
    if pk:
        kw["policy_kwargs"] = pk
    return kw
