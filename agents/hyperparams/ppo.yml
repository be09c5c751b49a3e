# PPO hyperparameters per env id (rl-zoo style). Override on the command line:
#   python -m agents.train --env WedgeClutch-v0 --hyperparams n_envs=8 learning_rate=lin_1e-4
# Horizon: one step is 1 ms and an episode 1500 steps; gamma 0.99 weighs ~100 ms ahead, about
# the time a 2.5 kN force change takes at the current limit (TASK.md), and more than the 50 ms
# reference preview in the observation.
# frame_stack: observations stacked (SB3 VecFrameStack over the normalised observation).
# residual: the action is added to the physics prior of agents/prior.py (plain PPO did not
#   learn to engage in the time budget; see agents/README.md).
# normalize: clip_reward=1000 because SB3's default clip (10) cuts the termination penalty
#   (4 per remaining step) to less than the cost of continuing, which taught the policy at
#   6.5 deg that a self-lock is cheap.
WedgeClutch-v0:
  n_envs: 32
  n_timesteps: 1.0e6
  policy: MlpPolicy
  n_steps: 256
  batch_size: 2048
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: 1.0e-4
  ent_coef: 0.0
  vf_coef: 0.5
  clip_range: 0.1
  target_kl: 0.03
  n_epochs: 10
  max_grad_norm: 0.5
  normalize: "dict(norm_obs=True, norm_reward=True, clip_obs=10.0, clip_reward=1000.0)"
  policy_kwargs: "dict(log_std_init=-3.0, net_arch=dict(pi=[64, 64], vf=[128, 128]), activation_fn=nn.Tanh, ortho_init=True)"
  frame_stack: 1
  residual: true
  # PD force feedback + static and ramp feedforward; the fill brakes at 0.9 of the maximum
  # deceleration (as at 6.5 deg): alone 0.14 % rmse (mean of 20 training-range seeds)
  prior: "dict(k_p=1.0e-2, k_d=5.0e-4, brake_fraction=0.9, rate_feedforward=True)"

WedgeClutchNearCritical-v0:
  n_envs: 16
  n_timesteps: 1.5e6
  policy: MlpPolicy
  n_steps: 256
  batch_size: 1024
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: lin_3e-4
  ent_coef: 0.0
  vf_coef: 0.5
  clip_range: 0.2
  n_epochs: 10
  max_grad_norm: 0.5
  normalize: "dict(norm_obs=True, norm_reward=True, clip_obs=10.0, clip_reward=1000.0)"
  policy_kwargs: "dict(log_std_init=-2.0, net_arch=dict(pi=[64, 64], vf=[128, 128]), activation_fn=nn.Tanh, ortho_init=True)"
  frame_stack: 1
  residual: true

WedgeClutchUnstable-v0:
  n_envs: 32
  n_timesteps: 1.0e6
  policy: MlpPolicy
  n_steps: 256
  batch_size: 2048
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: 1.0e-4
  ent_coef: 0.0
  vf_coef: 0.5
  clip_range: 0.1
  target_kl: 0.03
  n_epochs: 10
  max_grad_norm: 0.5
  normalize: "dict(norm_obs=True, norm_reward=True, clip_obs=10.0, clip_reward=1000.0)"
  policy_kwargs: "dict(log_std_init=-3.0, net_arch=dict(pi=[64, 64], vf=[128, 128]), activation_fn=nn.Tanh, ortho_init=True)"
  frame_stack: 1
  residual: true
  # PD force feedback + static and ramp feedforward; the fill brakes at 0.9 of the maximum
  # deceleration (at 0.5 it reached contact at 6.5 deg only after t_fill): alone 0.8 % rmse
  prior: "dict(k_p=1.0e-2, k_d=5.0e-4, brake_fraction=0.9, rate_feedforward=True)"

WedgeClutchRandom-v0:
  n_envs: 32
  n_timesteps: 1.0e6
  policy: MlpPolicy
  n_steps: 256
  batch_size: 2048
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: 3.0e-4
  ent_coef: 0.0
  vf_coef: 0.5
  clip_range: 0.1
  target_kl: 0.05
  n_epochs: 10
  max_grad_norm: 0.5
  normalize: "dict(norm_obs=True, norm_reward=True, clip_obs=10.0, clip_reward=1000.0)"
  policy_kwargs: "dict(log_std_init=-2.5, net_arch=dict(pi=[64, 64], vf=[128, 128]), activation_fn=nn.Tanh, ortho_init=True)"
  frame_stack: 8
  residual: true
  # the angle is unknown: fill to the 9 deg contact angle, then creep at >= 60 rad/s until the
  # force sensor shows contact; PD feedback dominates the centre-of-range feedforward
  # (k_F of 8 deg, 0.12 is 1.25e-4 A/N; over the ranges the true one is -2.1e-4 .. 4.7e-4)
  prior: "dict(k_p=2.0e-2, k_d=5.0e-4, brake_fraction=0.9, fill_alpha_deg=9.0, creep_speed=60.0)"

# ---------------------------------------------------------------- plain PPO (no physics prior)
# `python -m agents.train --env WedgeClutch-v0 --variant plain ...` reads `<env>-plain`.
# The action is the current command itself (no prior, no feedforward), the env's default
# sensors observation. What made it learn to engage (agents/README.md, "Plain PPO"):
# - use_sde (gSDE, noise resampled every sde_sample_freq = 100 steps = 100 ms): white Gaussian
#   noise at 1 kHz is low-passed away by the motor inertia and never closes the 2 mm clearance;
#   with i.i.d. noise (log_std_init -1) the policy stayed at home (75 % rmse) for 750k steps;
# - gamma 0.995 (~200 ms horizon: the fill takes ~0.18 s before any force appears);
# - env_kwargs: on_zeno='truncate' (rare chattering steps under exploration end the episode
#   instead of raising); reward_clip=2.0 (per-step cost clip, default 4; the termination
#   penalty is clip x steps left, so an overload still costs at least twice staying at home
#   for the rest of the episode: a crash never pays, but the fear of one is halved).
# The shipped plain policy (agents/policies/plain/WedgeClutch-v0) is this entry for 5M steps
# (seed 21), continued for 8M steps (seed 22) with --init-from <stage 1 run>:best_rmse and
# --hyperparams gamma=0.998 gae_lambda=0.97 (longer credit for the fill); see agents/README.md.
WedgeClutch-v0-plain:
  n_envs: 32
  n_timesteps: 5.0e6
  policy: MlpPolicy
  n_steps: 512
  batch_size: 4096
  gamma: 0.995
  gae_lambda: 0.95
  learning_rate: lin_3e-4
  ent_coef: 0.0
  vf_coef: 0.5
  clip_range: 0.2
  n_epochs: 10
  max_grad_norm: 0.5
  use_sde: true
  sde_sample_freq: 100
  normalize: "dict(norm_obs=True, norm_reward=True, clip_obs=10.0, clip_reward=1000.0)"
  policy_kwargs: "dict(log_std_init=-2.5, net_arch=dict(pi=[128, 128], vf=[128, 128]), activation_fn=nn.Tanh, ortho_init=True)"
  env_kwargs: "dict(on_zeno='truncate', reward_clip=2.0)"
  frame_stack: 1
  residual: false

# 6.5 deg (the slip model is unstable): the same settings; the shipped plain policy was
# warm-started from the plain WedgeClutch-v0 one (--init-from; agents/README.md).
WedgeClutchUnstable-v0-plain:
  n_envs: 32
  n_timesteps: 5.0e6
  policy: MlpPolicy
  n_steps: 512
  batch_size: 4096
  gamma: 0.998
  gae_lambda: 0.97
  learning_rate: lin_3e-4
  ent_coef: 0.0
  vf_coef: 0.5
  clip_range: 0.2
  n_epochs: 10
  max_grad_norm: 0.5
  use_sde: true
  sde_sample_freq: 100
  normalize: "dict(norm_obs=True, norm_reward=True, clip_obs=10.0, clip_reward=1000.0)"
  policy_kwargs: "dict(log_std_init=-2.5, net_arch=dict(pi=[128, 128], vf=[128, 128]), activation_fn=nn.Tanh, ortho_init=True)"
  env_kwargs: "dict(on_zeno='truncate', reward_clip=2.0)"
  frame_stack: 1
  residual: false
