# SAC (stable-baselines3) from scratch on the -v1 ids (the learnable design, docs/task.md), in the
# rl-zoo3 format exactly:
#   python -m rl_zoo3.train --algo sac --env WedgeClutch-v1 --gym-packages wedge_env \
#       -conf agents/hyperparams/sac.yml
#   wedge-env train --env WedgeClutch-v1 --algo sac --out runs/sac
# Chosen on validation seeds in 10-minute runs on the design (lr 3e-4 / 8 envs: 24 % rmse at
# 100k decisions; lr 1e-3 / 16 envs: 11 % at 140k): 16 envs (16 transitions per gradient step),
# lr 1e-3, gamma 0.98 as PPO, [256, 256] ReLU actor and critics (SB3's default), VecNormalize
# obs and reward (clip_reward 1000, as PPO), the contact curriculum and the preload weight
# w_pre 1.0 of PPO's WedgeClutch-v1 entry (with the id's 0.2, 250k decisions reached 7.9 %;
# with 1.0, 2.3 %: docs/results/rl/WedgeClutch-v1). Budget 450k decisions: about 20 min on one
# of the 2 cores (SAC steps at ~350 decisions/s).
WedgeClutch-v1: &v1
  n_envs: 16
  n_timesteps: !!float 4.5e5
  policy: MlpPolicy
  learning_rate: !!float 1e-3
  buffer_size: 1000000
  learning_starts: 100
  batch_size: 256
  tau: 0.005
  gamma: 0.98
  train_freq: 1
  gradient_steps: 1
  normalize: {norm_obs: true, norm_reward: true, clip_obs: 10.0, clip_reward: 1000.0}
  env_kwargs: {contact_start_prob: 0.3, w_pre: 1.0}

WedgeClutchNearCritical-v1:
  <<: *v1

WedgeClutchUnstable-v1:
  <<: *v1

WedgeClutchRandom-v1:
  <<: *v1
