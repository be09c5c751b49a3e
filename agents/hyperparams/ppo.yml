# PPO from scratch (no physics prior, no feedforward), one entry per registered env id, in the
# format of rl-baselines3-zoo (rl-zoo3) exactly, so that both of these read this file:
#   python -m rl_zoo3.train --algo ppo --env WedgeClutch-v0 --gym-packages wedge_env \
#       -conf agents/hyperparams/ppo.yml
#   python -m agents.train --env WedgeClutch-v0 --variant plain
# Project-only settings (the residual variant on the physics prior and which variant
# `agents.train` trains by default) live in agents/hyperparams/project.yml, which rl-zoo3 never
# reads. Floats with an exponent are written `!!float 1e6` (YAML 1.1 reads 1.0e6 as a string).
#
# Why these settings (agents/README.md, "Plain PPO"):
# - use_sde (gSDE, noise resampled every sde_sample_freq = 100 steps = 100 ms): white Gaussian
#   noise at 1 kHz is low-passed away by the motor inertia and never closes the 2 mm clearance;
#   with i.i.d. noise (log_std_init -1) the policy stayed at home (75 % rmse) for 750k steps;
# - gamma 0.995 (~200 ms horizon: the fill takes ~0.18 s before any force appears);
# - env_kwargs: on_zeno 'truncate' (rare chattering steps under exploration end the episode
#   instead of raising); reward_clip 2.0 (per-step cost clip, default 4; the termination
#   penalty is clip x steps left, so an overload still costs at least twice staying at home
#   for the rest of the episode);
# - normalize: clip_reward 1000 because SB3's default clip (10) cuts the termination penalty
#   to less than the cost of continuing.
# The shipped plain WedgeClutch-v0 policy is this entry for 5M steps (seed 21), continued for
# 8M steps (seed 22) with gamma 0.998 and gae_lambda 0.97 (agents/README.md).
WedgeClutch-v0:
  n_envs: 32
  n_timesteps: !!float 5e6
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
  normalize: {norm_obs: true, norm_reward: true, clip_obs: 10.0, clip_reward: 1000.0}
  policy_kwargs: "dict(log_std_init=-2.5, net_arch=dict(pi=[128, 128], vf=[128, 128]), activation_fn=nn.Tanh, ortho_init=True)"
  env_kwargs: {on_zeno: truncate, reward_clip: 2.0}

# Not tuned for this id: the WedgeClutch-v0 settings.
WedgeClutchNearCritical-v0:
  n_envs: 32
  n_timesteps: !!float 5e6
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
  normalize: {norm_obs: true, norm_reward: true, clip_obs: 10.0, clip_reward: 1000.0}
  policy_kwargs: "dict(log_std_init=-2.5, net_arch=dict(pi=[128, 128], vf=[128, 128]), activation_fn=nn.Tanh, ortho_init=True)"
  env_kwargs: {on_zeno: truncate, reward_clip: 2.0}

# 6.5 deg (the slip model is unstable): the shipped plain policy was warm-started from the plain
# WedgeClutch-v0 one (agents.train --init-from; agents/README.md).
WedgeClutchUnstable-v0:
  n_envs: 32
  n_timesteps: !!float 5e6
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
  normalize: {norm_obs: true, norm_reward: true, clip_obs: 10.0, clip_reward: 1000.0}
  policy_kwargs: "dict(log_std_init=-2.5, net_arch=dict(pi=[128, 128], vf=[128, 128]), activation_fn=nn.Tanh, ortho_init=True)"
  env_kwargs: {on_zeno: truncate, reward_clip: 2.0}

# Not tuned for this id: the WedgeClutch-v0 settings with an 8-frame observation history (the
# angle and friction are drawn per episode and not observed).
WedgeClutchRandom-v0:
  n_envs: 32
  n_timesteps: !!float 5e6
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
  frame_stack: 8
  normalize: {norm_obs: true, norm_reward: true, clip_obs: 10.0, clip_reward: 1000.0}
  policy_kwargs: "dict(log_std_init=-2.5, net_arch=dict(pi=[128, 128], vf=[128, 128]), activation_fn=nn.Tanh, ortho_init=True)"
  env_kwargs: {on_zeno: truncate, reward_clip: 2.0}

# ---------------------------------------------------------------- the -v1 ids (the learnable design)
# The -v1 ids present the task for learning (docs/task.md "v1"): 10 ms decisions, tracking-error
# features, an |e| + e^2 reward with a preload target before the fill, a fill potential, 20 N
# force-sensor noise and a 4096-count encoder. These entries are PPO from scratch on them:
# `wedge-env train --env <id> --algo ppo --out runs/x` is the whole training. Why:
# - gamma 0.98 (~0.5 s at 10 ms; also the env's shaping_gamma), gae 0.95, lr 6e-4 constant;
# - 32 envs x n_steps 64 (2048 decisions per update), batch 512, 10 epochs;
# - i.i.d. Gaussian exploration (log_std_init -1, no gSDE: at 10 ms the noise is not
#   low-passed away by the motor as it was at 1 ms);
# - tanh [64, 64] actor, [128, 128] critic; VecNormalize obs and reward (clip_reward 1000: the
#   termination penalty must not be clipped away);
# - env_kwargs contact_start_prob 0.3: a curriculum, 30 % of training episodes start at rest at
#   contact (evaluation always starts at home, the id's default);
# - WedgeClutch-v1 only: env_kwargs w_pre 1.0 (the id's default 0.2) in training, a reward
#   weight: the cost of not holding the light preload before the reference starts. With 0.2
#   PPO learnt to track but started the fill late and stayed on that plateau (three seeds,
#   docs/results/rl/WedgeClutch-v1); the reward weight changes no metric. The other ids keep
#   their own env_kwargs (the settings their shipped policies were trained with).
WedgeClutch-v1: &v1
  n_envs: 32
  n_timesteps: !!float 1.4e6
  policy: MlpPolicy
  n_steps: 64
  batch_size: 512
  gamma: 0.98
  gae_lambda: 0.95
  learning_rate: !!float 6e-4
  ent_coef: 0.0
  vf_coef: 0.5
  clip_range: 0.2
  n_epochs: 10
  max_grad_norm: 0.5
  use_sde: false
  normalize: {norm_obs: true, norm_reward: true, clip_obs: 10.0, clip_reward: 1000.0}
  policy_kwargs: "dict(log_std_init=-1.0, net_arch=dict(pi=[64, 64], vf=[128, 128]), activation_fn=nn.Tanh)"
  env_kwargs: {contact_start_prob: 0.3, w_pre: 1.0}

# 7 deg: the WedgeClutch-v1 settings, with the id's own preload weight.
WedgeClutchNearCritical-v1:
  <<: *v1
  env_kwargs: {contact_start_prob: 0.3}

# 6.5 deg (unstable slip model): the WedgeClutch-v1 settings, with the id's own preload weight.
WedgeClutchUnstable-v1:
  <<: *v1
  env_kwargs: {contact_start_prob: 0.3}

# angle 6-10 deg and friction 0.10-0.14 drawn per episode, not observed: the integral and rate
# of the error are the policy's only adaptation (no history).
WedgeClutchRandom-v1:
  <<: *v1
  n_timesteps: !!float 1.2e6
  env_kwargs: {contact_start_prob: 0.3}

# 7 deg with friction that rises as the slip slows and falls as the pack heats (issue 24): the
# slip model turns unstable inside the engagement. The WedgeClutch-v1 settings, no tuning.
WedgeClutchFade-v1:
  <<: *v1
  env_kwargs: {contact_start_prob: 0.3}

# the fade family (friction, its slip-speed rise, driveline inertia and initial slip speed drawn
# per episode, not observed): the WedgeClutchRandom-v1 settings.
WedgeClutchFadeRandom-v1:
  <<: *v1
  n_timesteps: !!float 1.2e6
  env_kwargs: {contact_start_prob: 0.3}
