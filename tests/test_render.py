"""rgb_array rendering: frame shape and content, one reused figure, incremental = one-shot."""

from __future__ import annotations

import copy
import pickle

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("matplotlib")

import wedge_env  # noqa: E402, F401
from wedge_env.baselines import PIController  # noqa: E402
from wedge_env.modes import MODE_KEYS  # noqa: E402
from wedge_env.render import HEIGHT, WIDTH, EpisodeRenderer, render_episode  # noqa: E402


@pytest.fixture(scope="module")
def episode():
    """History columns of 600 PI-controlled steps of WedgeClutch-v0, its params and t_end."""
    env = gym.make("WedgeClutch-v0")
    ctrl = PIController()
    ctrl.reset(0)
    obs, info = env.reset(seed=0)
    hist = {"t": [0.0], "F": [info["F_n"]], "ref": [info["reference"]], "I": [0.0]}
    hist["mode"] = [MODE_KEYS.index(info["mode"])]
    for _ in range(600):
        obs, _, _, _, info = env.step(ctrl.act(obs, info))
        for key, value in (("t", info["t"]), ("F", info["F_n"]), ("ref", info["reference"])):
            hist[key].append(value)
        hist["I"].append(info["current"])
        hist["mode"].append(MODE_KEYS.index(info["mode"]))
    assert max(hist["F"]) > 500.0  # the PI engaged: there is a force curve to draw
    return hist, info["params"], env.unwrapped.episode_seconds


def _prefix(hist: dict, n: int) -> dict:
    return {k: v[:n] for k, v in hist.items()}


def _grown(renderer, hist: dict, params, t_end, stops, every: int = 3, live=None):
    """Frames at the step counts ``stops`` of one growing history ``live`` (as the env hands it
    over), drawn every step for the first 100 steps and then every ``every`` steps."""
    live = {k: [] for k in hist} if live is None else live
    frames = []
    for n in range(1, max(stops) + 1):
        for k in hist:
            live[k].append(hist[k][n - 1])
        if n in stops or n <= 100 or n % every == 0:
            frame = renderer(live, params, t_end)
            if n in stops:
                frames.append(frame)
    return frames


def test_env_render_frame_shape_and_dtype():
    env = gym.make("WedgeClutch-v0", render_mode="rgb_array")
    env.reset(seed=1)
    for _ in range(50):
        env.step(np.array([0.8], np.float32))
    frame = env.render()
    assert frame.shape == (HEIGHT, WIDTH, 3) and frame.dtype == np.uint8
    assert frame.min() < 100 and frame.max() == 255  # dark lines on a white figure
    env.close()


def test_frames_change_with_the_state_and_reuse_one_figure(episode):
    hist, params, t_end = episode
    renderer = EpisodeRenderer()
    f1, f2, f3 = _grown(renderer, hist, params, t_end, (250, 400, 601))
    fig = renderer.figure
    for f in (f1, f2, f3):
        assert f.shape == (HEIGHT, WIDTH, 3) and f.dtype == np.uint8
    assert not np.shares_memory(f1, f2)  # a new array per frame (RecordVideo keeps them)
    assert (f1 != f2).any(axis=2).mean() > 1e-3 and (f2 != f3).any(axis=2).mean() > 1e-3
    assert renderer.full_draws == 1  # one background for the whole episode
    # a new episode (a new history, as the env makes at reset): same figure, one more background
    other = dict(hist, F=[2.0 * f for f in hist["F"]])
    live = {k: [] for k in hist}
    f4 = _grown(renderer, other, params, t_end, (601,), live=live)[0]
    assert renderer.figure is fig and renderer.full_draws == 2
    assert (f4 != f3).any(axis=2).mean() > 1e-3
    # the same history again: identical frame, nothing redrawn
    again = renderer(live, params, t_end)
    assert np.array_equal(again, f4) and renderer.full_draws == 2
    # a new history that happens to match the old one's time at the last drawn point: redrawn
    # from scratch (no stale curve of the old episode left on the canvas)
    renderer(_prefix(hist, 100), params, t_end)
    redrawn = renderer(_prefix(other, 300), params, t_end)
    assert renderer.full_draws == 4
    assert np.array_equal(redrawn, render_episode(_prefix(other, 300), params, t_end))


def test_incremental_frames_match_a_one_shot_drawing(episode):
    """Drawing segment by segment gives the full drawing, up to antialiasing at line edges."""
    hist, params, t_end = episode
    inc = _grown(EpisodeRenderer(), hist, params, t_end, (601,))[0]
    one = render_episode(hist, params, t_end)
    blank = render_episode(_prefix(hist, 1), params, t_end)
    assert one.shape == inc.shape

    def differ(a, b):
        return np.abs(a.astype(int) - b).max(axis=2) > 60

    lines = differ(blank, one)  # the pixels the data lines cover
    assert lines.mean() > 3e-3
    near = lines.copy()  # within one pixel of a line
    for axis in (0, 1):
        for shift in (-1, 1):
            near |= np.roll(lines, shift, axis=axis)
    off = differ(inc, one)
    assert off.mean() < 0.35 * lines.mean(), (off.mean(), lines.mean())
    assert not (off & ~near).any()  # no line drawn anywhere else


def test_axis_grows_for_large_forces_and_params_change_the_title(episode):
    hist, params, t_end = episode
    renderer = EpisodeRenderer()
    renderer(_prefix(hist, 300), params, t_end)
    ax_f = renderer.figure.axes[0]
    assert ax_f.get_ylim()[1] < 10.0
    big = {k: list(v[:301]) for k, v in hist.items()}
    big["F"][-1] = 20e3
    renderer(big, params, t_end)
    assert ax_f.get_ylim()[1] > 20.0 and renderer.full_draws == 2
    unstable = type(params)(alpha_deg=6.5)
    renderer(big, unstable, t_end)
    assert "6.50 deg" in ax_f.get_title() and "unstable" in ax_f.get_title()
    assert renderer.full_draws == 3


def test_renderer_pickles_and_copies_without_its_figure(episode):
    hist, params, t_end = episode
    renderer = EpisodeRenderer()
    first = renderer(_prefix(hist, 400), params, t_end)
    for clone in (pickle.loads(pickle.dumps(renderer)), copy.deepcopy(renderer)):
        assert clone.figure is None
        assert np.array_equal(clone(_prefix(hist, 400), params, t_end), first)
    renderer.close()
    assert renderer.figure is None
    assert np.array_equal(renderer(_prefix(hist, 400), params, t_end), first)


def test_env_render_reuses_one_renderer():
    env = gym.make("WedgeClutch-v0", render_mode="rgb_array")
    env.reset(seed=2)
    env.step(np.array([0.8], np.float32))
    first = env.render()
    renderer = env.unwrapped._renderer
    assert isinstance(renderer, EpisodeRenderer)
    fig = renderer.figure
    env.step(np.array([0.8], np.float32))
    second = env.render()
    env.reset(seed=3)
    env.render()
    assert env.unwrapped._renderer is renderer and renderer.figure is fig
    assert renderer.full_draws == 2  # once per episode
    assert first.shape == second.shape == (HEIGHT, WIDTH, 3)
