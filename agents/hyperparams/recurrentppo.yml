# RecurrentPPO (sb3-contrib, an LSTM policy) from scratch on the -v1 ids, in the rl-zoo3 format
# (rl-zoo3 calls this algorithm ppo_lstm):
#   python -m rl_zoo3.train --algo ppo_lstm --env WedgeClutchRandom-v1 --gym-packages wedge_env \
#       -conf agents/hyperparams/recurrentppo.yml
#   wedge-env train --env WedgeClutchRandom-v1 --algo recurrentppo --out runs/rppo
# The PPO entries' settings (ppo.yml) with a 64-unit LSTM before the [64, 64] actor: a memory
# that can identify the unknown angle and friction of WedgeClutchRandom from the episode so far.
WedgeClutch-v1: &v1
  n_envs: 32
  n_timesteps: !!float 3e5
  policy: MlpLstmPolicy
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
  policy_kwargs: "dict(log_std_init=-1.0, lstm_hidden_size=64, net_arch=dict(pi=[64, 64], vf=[128, 128]), activation_fn=nn.Tanh)"
  env_kwargs: {contact_start_prob: 0.3}

# 3e5 decisions (about 13-20 min on one of the 2 cores), the budget that met the target on
# WedgeClutch-v1 (its held-out mean first fell below 5 % at 125k)
WedgeClutchNearCritical-v1:
  <<: *v1
  n_timesteps: !!float 3e5

# the same budget; not enough here: 16.7 / 27.8 % on the held-out seeds after 3e5 (still
# improving; docs/results/rl/WedgeClutchUnstable-v1)
WedgeClutchUnstable-v1:
  <<: *v1
  n_timesteps: !!float 3e5

WedgeClutchRandom-v1:
  <<: *v1
  n_timesteps: !!float 1.2e6
