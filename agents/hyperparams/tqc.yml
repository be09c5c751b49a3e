# TQC (sb3-contrib) from scratch on the -v1 ids (the learnable design, docs/task.md), in the
# rl-zoo3 format exactly:
#   python -m rl_zoo3.train --algo tqc --env WedgeClutch-v1 --gym-packages wedge_env \
#       -conf agents/hyperparams/tqc.yml
#   wedge-env train --env WedgeClutch-v1 --algo tqc --out runs/tqc
# Not tuned separately: the settings of sac.yml (chosen for SAC on validation seeds) with TQC's
# default critics (2 nets x 25 quantiles, the top 2 per net dropped), and sac.yml's preload
# weight w_pre 1.0 in training. Budget 450k decisions, SAC's: at 250k seed 0 was still improving
# (6.0 % mean on its tracking seeds, docs/results/rl/WedgeClutch-v1/tqc-s0-250k.csv; TQC's
# gradient step costs more than SAC's).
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
  top_quantiles_to_drop_per_net: 2
  normalize: {norm_obs: true, norm_reward: true, clip_obs: 10.0, clip_reward: 1000.0}
  env_kwargs: {contact_start_prob: 0.3, w_pre: 1.0}

WedgeClutchNearCritical-v1:
  <<: *v1

WedgeClutchUnstable-v1:
  <<: *v1

WedgeClutchRandom-v1:
  <<: *v1
