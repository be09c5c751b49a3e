"""What ``render_mode="human"`` does, as docs/rl.md says (rl-zoo3 ``enjoy`` without
``--no-render`` asks for it): ``gym.make`` wraps the ``rgb_array`` env in gymnasium's
``HumanRendering``, which needs pygame; the env class itself refuses the mode."""

from __future__ import annotations

import importlib.util

import gymnasium as gym
import pytest
from gymnasium.error import DependencyNotInstalled
from gymnasium.wrappers import HumanRendering

from wedge_env.env import WedgeClutchEnv


@pytest.mark.parametrize("env_id", ["WedgeClutch-v0", "WedgeClutchUnstable-v1"])
def test_gym_make_human_wraps_the_rgb_array_frames(env_id):
    with pytest.warns(UserWarning, match="HumanRendering"):
        env = gym.make(f"wedge_env:{env_id}", render_mode="human")
    try:
        assert isinstance(env, HumanRendering)
        assert env.unwrapped.render_mode == "rgb_array"
        if importlib.util.find_spec("pygame") is None:
            with pytest.raises(DependencyNotInstalled, match="pygame is not installed"):
                env.reset(seed=0)
    finally:
        if importlib.util.find_spec("pygame") is not None:
            env.close()


def test_the_env_class_refuses_human_naming_render_mode():
    with pytest.raises(ValueError, match="render_mode"):
        WedgeClutchEnv(render_mode="human")
