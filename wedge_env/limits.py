"""Work and memory bounds of the envs, checked when an env is made (before any allocation).

Measured on numpy 2.4 (tracemalloc, reset of a 60-100 s episode): a single env holds about
180 B per plant step of its episode at reset (reference grid, its observation block, noise,
their lists), and a render history about as much again; the vector env about 60 B per env and
grid step (time-major grid, info grid, noise) plus up to 150 kB per env (a randomized env's own
discretisation). The bounds keep one env below about 0.7 GB and one vector env below about
2 GB plus 2.5 GB: what a 16 GB laptop holds next to its other work.
"""

from __future__ import annotations

#: most plant steps (``episode_seconds / control_dt``) of one episode: 1 h at the default 1 ms
MAX_PLANT_STEPS = 3_600_000
#: bytes per plant step of a single env's episode at reset (measured, rounded up)
BYTES_PER_PLANT_STEP = 180
#: most sub-envs of one native vector env (4x the 4096 of ``bench_env`` and ``train``)
MAX_NUM_ENVS = 16_384
#: most ``num_envs x grid steps`` of one native vector env (2**25, 16384 envs of 1.5 s)
MAX_VECTOR_CELLS = 2**25
#: bytes per env and grid step of the vector env (measured, rounded up)
BYTES_PER_VECTOR_CELL = 60


def check_plant_steps(n_steps: int, episode_seconds: float, control_dt: float) -> None:
    """ValueError naming ``episode_seconds / control_dt`` if an episode has more than
    :data:`MAX_PLANT_STEPS` plant steps."""
    if n_steps > MAX_PLANT_STEPS:
        raise ValueError(
            f"episode_seconds / control_dt = {episode_seconds!r} / {control_dt!r} = {n_steps} "
            f"plant steps per episode, more than {MAX_PLANT_STEPS} (1 h at 1 ms; about "
            f"{_gb(n_steps * BYTES_PER_PLANT_STEP)} GB at reset): shorten the episode or "
            f"lengthen control_dt"
        )


def check_vector_size(num_envs: int, grid_length: int = 1) -> None:
    """ValueError naming ``num_envs`` if a vector env of ``num_envs`` episodes of
    ``grid_length`` grid steps is larger than :data:`MAX_NUM_ENVS` / :data:`MAX_VECTOR_CELLS`."""
    if num_envs > MAX_NUM_ENVS:
        raise ValueError(
            f"num_envs must be <= {MAX_NUM_ENVS} (up to 0.25 MB per env: about "
            f"{_gb(MAX_NUM_ENVS * 250e3)} GB at the limit), got {num_envs}"
        )
    cells = num_envs * grid_length
    if cells > MAX_VECTOR_CELLS:
        raise ValueError(
            f"num_envs x grid steps per episode (plant steps + preview) = {num_envs} x "
            f"{grid_length} = {cells}, more than {MAX_VECTOR_CELLS} (about "
            f"{_gb(cells * BYTES_PER_VECTOR_CELL)} GB): fewer envs or shorter episodes"
        )


def _gb(n_bytes: float) -> str:
    return f"{n_bytes / 1e9:.3g}"
