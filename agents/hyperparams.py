"""Hyperparameters per env id in the rl-zoo3 format, plus the project's own variants.

``agents/hyperparams/<algo>.yml`` (``ppo.yml``) is an rl-zoo3 hyperparameter file exactly: one
entry per registered env id, the algorithm's keys only (PPO from scratch), so that
``python -m rl_zoo3.train --algo ppo --env ID --gym-packages wedge_env -conf
agents/hyperparams/ppo.yml`` runs it. ``agents/hyperparams/project.yml`` holds what rl-zoo3 must
not read: per algorithm a ``default_variant`` and ``variants`` (full entries with the project
keys ``residual`` and ``prior``). An entry key is ``<env id>`` (the default variant) or
``<env id>-<variant>``; the variant ``plain`` is the ``<algo>.yml`` entry itself. The file's
stem names the algorithm (:data:`ALGO_KEYS`: ``ppo``, ``recurrentppo``, ``sac``, ``tqc``),
whose constructor keys are the valid ones besides rl-zoo3's own (:data:`OWN_KEYS`).

Values that name Python objects are parsed by a small whitelist (:func:`parse_python_literal`),
never ``eval``: ``policy_kwargs`` may be a YAML mapping or a string such as
``"dict(log_std_init=-1.5, net_arch=[64, 64], activation_fn=nn.Tanh)"``;
``learning_rate`` and ``clip_range`` may be a number or ``"lin_<value>"`` (linear decay to 0).
"""

from __future__ import annotations

import ast
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import yaml

#: folder of the shipped hyperparameter files
HYPERPARAMS_DIR = Path(__file__).with_name("hyperparams")
#: the shipped PPO file (rl-zoo3 format)
DEFAULT_FILE = HYPERPARAMS_DIR / "ppo.yml"
#: name of the project-only settings file, looked up beside the algorithm file
PROJECT_NAME = "project.yml"
#: the variant that is the algorithm file's entry itself (from scratch, no prior)
PLAIN = "plain"
#: activation names accepted in policy_kwargs (``nn.Tanh``, ``"tanh"``, ...)
ACTIVATIONS = {"tanh": "Tanh", "relu": "ReLU", "elu": "ELU", "leaky_relu": "LeakyReLU"}
#: keys that are ours or rl-zoo3's (not PPO arguments)
OWN_KEYS = (
    "n_envs",
    "n_timesteps",
    "policy",
    "normalize",
    "frame_stack",
    "env_kwargs",
    "residual",
    "prior",
    "train_randomize",
    "privileged_critic",
)
#: keys only project.yml may set (rl-zoo3 would pass them to the algorithm and fail):
#: ``residual`` + ``prior`` (agents.prior); ``train_randomize`` (a ``randomize`` mapping for the
#: training envs only: train on a wider family than the id's, evaluate on the id's own);
#: ``privileged_critic`` (field -> (lo, hi): the critic also sees the episode's true values,
#: scaled to [-1, 1] over (lo, hi), the actor never does: agents.privileged)
PROJECT_KEYS = ("residual", "prior", "train_randomize", "privileged_critic")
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
#: SAC constructor arguments settable from the file (TQC adds its own below)
SAC_KEYS = (
    "learning_rate",
    "buffer_size",
    "learning_starts",
    "batch_size",
    "tau",
    "gamma",
    "train_freq",
    "gradient_steps",
    "optimize_memory_usage",
    "ent_coef",
    "target_update_interval",
    "target_entropy",
    "use_sde",
    "sde_sample_freq",
    "use_sde_at_warmup",
    "policy_kwargs",
)
#: constructor arguments per algorithm (= the stem of its ``<algo>.yml``); RecurrentPPO takes
#: PPO's (its LSTM settings go in ``policy_kwargs``)
ALGO_KEYS = {
    "ppo": PPO_KEYS,
    "recurrentppo": PPO_KEYS,
    "sac": SAC_KEYS,
    "tqc": (*SAC_KEYS, "top_quantiles_to_drop_per_net"),
}
_ALL_ALGO_KEYS = tuple(dict.fromkeys(k for keys in ALGO_KEYS.values() for k in keys))
_KEY = re.compile(r"^(?P<env>.+?-v\d+)(?:-(?P<variant>[A-Za-z0-9_-]+))?$")


#: network size limit (for ``--hyperparams``, hyperparameter files and ``run.json`` alike): at
#: most this many hidden layers of at most this many units per network, and this many LSTM
#: units. A 1024 x 1024 layer is 8 MiB of float64 weights, within what the policy loader reads
#: per array (16 MiB); 16 such layers, their gradients and Adam moments, for SAC's actor and
#: two critics with their targets, stay below 2 GiB (a laptop's share)
MAX_NET_LAYERS = 16
MAX_NET_UNITS = 1024
MAX_LSTM_UNITS = 512
#: the ``net_arch`` keys of SB3's actor-critic (``pi``, ``vf``) and SAC / TQC (``pi``, ``qf``)
NET_ARCH_KEYS = ("pi", "vf", "qf")


def check_policy_kwargs(policy_kwargs: Any, source: str) -> None:
    """``ValueError`` naming ``source`` if ``policy_kwargs``' ``net_arch`` (a list of widths or a
    mapping of :data:`NET_ARCH_KEYS` to lists) or ``lstm_hidden_size`` exceeds the network size
    limit (:data:`MAX_NET_LAYERS`, :data:`MAX_NET_UNITS`, :data:`MAX_LSTM_UNITS`), checked before
    any network is built. The one check of ``--hyperparams``, hyperparameter files and the
    ``run.json`` of a run read back."""
    if policy_kwargs is None:
        return
    if not isinstance(policy_kwargs, dict):
        raise ValueError(f"{source}: policy_kwargs must be a mapping, got {policy_kwargs!r}")
    limit = f"at most {MAX_NET_LAYERS} layers of 1 to {MAX_NET_UNITS} units"
    arch = policy_kwargs.get("net_arch")
    if arch is not None:
        nets = arch if isinstance(arch, dict) else {"": arch}
        for key, widths in nets.items():
            name = f"net_arch.{key}" if key else "net_arch"
            if key and key not in NET_ARCH_KEYS:
                raise ValueError(f"{source}: policy_kwargs.{name}: unknown network {key!r}")
            ok = isinstance(widths, list) and len(widths) <= MAX_NET_LAYERS
            ok = ok and all(
                isinstance(w, int) and not isinstance(w, bool) and 1 <= w <= MAX_NET_UNITS
                for w in widths
            )
            if not ok:
                raise ValueError(f"{source}: policy_kwargs.{name} must be {limit}, got {widths!r}")
    hidden = policy_kwargs.get("lstm_hidden_size")
    if hidden is not None and (
        isinstance(hidden, bool) or not isinstance(hidden, int) or not 1 <= hidden <= MAX_LSTM_UNITS
    ):
        raise ValueError(
            f"{source}: policy_kwargs.lstm_hidden_size must be an integer in "
            f"[1, {MAX_LSTM_UNITS}], got {hidden!r}"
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
        if key not in OWN_KEYS + _ALL_ALGO_KEYS:
            raise ValueError(f"unknown hyperparameter {key!r}; known: {OWN_KEYS + _ALL_ALGO_KEYS}")
        out[key] = parse_value(value)
    return out


def split_key(key: str) -> tuple[str, str | None]:
    """``"WedgeClutch-v0-plain"`` -> ``("WedgeClutch-v0", "plain")``, a bare id -> variant None."""
    m = _KEY.match(key)
    if m is None:
        return key, None
    return m["env"], m["variant"]


def _read_yaml(path: Path, what: str) -> Any:
    try:
        with open(path) as fh:
            return yaml.safe_load(fh)
    except FileNotFoundError as exc:
        raise ValueError(f"{what} not found: {path}") from exc
    except yaml.YAMLError as exc:
        raise ValueError(f"{what} {path} is not valid YAML: {exc}") from exc


def project_settings(path: str | Path | None = None) -> dict[str, Any]:
    """The ``project.yml`` section of the algorithm file ``path`` (``{}`` if there is none)."""
    path = Path(path) if path is not None else DEFAULT_FILE
    project = path.with_name(PROJECT_NAME)
    if path.name == PROJECT_NAME or not project.is_file():
        return {}
    table = _read_yaml(project, "project hyperparameter file") or {}
    section = table.get(path.stem, {}) if isinstance(table, dict) else None
    if not isinstance(section, dict):
        raise ValueError(f"{project}: section {path.stem!r} must be a mapping")
    return section


def _check_keys(table: dict, source: str) -> None:
    """Every key of ``table`` is ``<id>`` or ``<id>-<variant>`` with ``<id>`` registered by
    wedge_env without a module part (:func:`wedge_env.registration.checked_env_id`; rl-zoo3
    imports the module of ``"module:Name-v0"``), else ``ValueError`` naming ``source``."""
    from wedge_env.registration import checked_env_id

    for key in table:
        checked_env_id(split_key(key)[0] if isinstance(key, str) else key, source, str(key))


def _entry(key: str, path: Path) -> tuple[dict[str, Any], bool]:
    """The raw entry of ``key`` and whether project keys are allowed in it.

    With a project section: an explicit variant must exist (``plain`` is the algorithm file's
    entry); a bare id takes the default variant if it has an entry for the id, else the
    algorithm file's entry. Without one (a file of one's own): the key itself.
    """
    table = _read_yaml(path, "hyperparameter file")
    if not isinstance(table, dict):
        raise ValueError(f"hyperparameter file {path} must map env ids to entries")
    _check_keys(table, f"hyperparameter file {path}")
    section = project_settings(path)
    for name, entries in (section.get("variants") or {}).items():
        if isinstance(entries, dict):
            _check_keys(entries, f"{path.with_name(PROJECT_NAME)}: variant {name!r}")
    env_id, variant = split_key(key)
    if section:
        chosen = variant or section.get("default_variant") or PLAIN
        if chosen != PLAIN:
            variants = section.get("variants") or {}
            entry = (variants.get(chosen) or {}).get(env_id)
            if entry is not None:
                return dict(entry), True
        if (variant is None or variant == PLAIN) and env_id in table:
            return dict(table[env_id]), False
    elif key in table:
        return dict(table[key]), True
    raise ValueError(f"no hyperparameters for {key!r} in {path}")


def has_entry(path: str | Path, key: str) -> bool:
    """Whether the hyperparameter file ``path`` has an entry for ``key`` (any variant rule)."""
    try:
        _entry(key, Path(path))
    except ValueError:
        return False
    return True


def algo_file(algo: str) -> Path:
    """The shipped hyperparameter file of ``algo`` (``agents/hyperparams/<algo>.yml``)."""
    return HYPERPARAMS_DIR / f"{algo}.yml"


def load_hyperparams(
    env_id: str,
    overrides: dict[str, Any] | None = None,
    path: str | Path | None = None,
    algo: str | None = None,
) -> dict[str, Any]:
    """The entry of ``env_id`` (``<id>`` or ``<id>-<variant>``), ``overrides`` applied, normalised.

    ``path`` is the algorithm file (default ``agents/hyperparams/ppo.yml``); the variants come
    from ``project.yml`` beside it (module docstring). ``algo`` (default: the file's stem if it
    names one of :data:`ALGO_KEYS`, else ``"ppo"``) decides which constructor keys are valid.
    """
    path = Path(path) if path is not None else DEFAULT_FILE
    if algo is None:
        algo = path.stem if path.stem in ALGO_KEYS else "ppo"
    if algo not in ALGO_KEYS:
        raise ValueError(f"algo must be one of {sorted(ALGO_KEYS)}, got {algo!r}")
    hp, from_project = _entry(env_id, path)
    if not from_project:
        own = sorted(set(hp) & set(PROJECT_KEYS))
        if own:
            raise ValueError(
                f"{path}: {env_id!r} sets project-only key(s) {own}, which rl-zoo3 would pass to "
                f"the algorithm; put them in {PROJECT_NAME}"
            )
    hp.update(overrides or {})
    unknown = set(hp) - set(OWN_KEYS + ALGO_KEYS[algo])
    if unknown:
        raise ValueError(f"unknown hyperparameter(s) {sorted(unknown)} for {env_id!r} in {path}")
    for key in ("policy_kwargs", "normalize", "env_kwargs", "prior"):
        if isinstance(hp.get(key), str):
            hp[key] = parse_python_literal(hp[key])
    check_policy_kwargs(hp.get("policy_kwargs"), f"hyperparameters of {env_id!r}")
    if hp.get("normalize") is True:
        hp["normalize"] = {}
    if "n_timesteps" in hp:
        hp["n_timesteps"] = _number("n_timesteps", hp["n_timesteps"], env_id)
    hp.setdefault("policy", "MlpPolicy")
    hp.setdefault("n_envs", 8)
    hp.setdefault("frame_stack", 1)
    hp.setdefault("env_kwargs", {})
    hp.setdefault("normalize", {})
    hp.setdefault("residual", False)
    hp.setdefault("prior", {})
    if not isinstance(hp["prior"], dict):
        raise ValueError(f"prior must be a mapping of prior options, got {hp['prior']!r}")
    for key in ("env_kwargs", "normalize"):
        if not isinstance(hp[key], dict):
            raise ValueError(f"{key} must be a mapping for {env_id!r}, got {hp[key]!r}")
    return hp


def _number(key: str, value: Any, env_id: str) -> float:
    try:
        return float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{key} must be a number for {env_id!r}, got {value!r}") from None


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
    return algo_kwargs(hp, "ppo")


def algo_kwargs(hp: dict[str, Any], algo: str = "ppo") -> dict[str, Any]:
    """The constructor arguments of ``algo`` in ``hp`` (schedules built, activations as torch
    classes, ``train_freq`` lists as tuples)."""
    from torch import nn

    if algo not in ALGO_KEYS:
        raise ValueError(f"algo must be one of {sorted(ALGO_KEYS)}, got {algo!r}")
    kw = {k: hp[k] for k in ALGO_KEYS[algo] if k in hp}
    if isinstance(kw.get("train_freq"), list):
        kw["train_freq"] = tuple(kw["train_freq"])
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
