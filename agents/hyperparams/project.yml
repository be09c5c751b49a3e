# Project-only hyperparameter settings, read by agents/hyperparams.py, never by rl-zoo3.
# One section per algorithm file beside this one (ppo -> ppo.yml):
#   default_variant: the variant `python -m agents.train --env ID` trains without --variant
#     (plain: `--algo ppo` is PPO from scratch on every id; the residual needs --variant residual);
#   variants: <name>: <env id>: a full entry (the algorithm's keys as in <algo>.yml, plus the
#     project keys `residual` and `prior`). The variant `plain` is <algo>.yml's entry itself
#     (PPO from scratch); `agents.train --variant NAME` reads variants[NAME].
ppo:
  default_variant: plain
  variants:
    # residual: the action is added to the physics prior of agents/prior.py (PD force feedback
    #   with static and ramp feedforward from the training scenario's nominal parameters); the
    #   shipped agents/policies/<env-id>/ policies. Settings tuned for a residual: a small
    #   initial action noise (log_std_init -3) around the prior's action.
    # Horizon: one step is 1 ms and an episode 1500 steps; gamma 0.99 weighs ~100 ms ahead,
    # about the time a 2.5 kN force change takes at the current limit (docs/task.md).
    residual:
      WedgeClutch-v0:
        n_envs: 32
        n_timesteps: !!float 1e6
        policy: MlpPolicy
        n_steps: 256
        batch_size: 2048
        gamma: 0.99
        gae_lambda: 0.95
        learning_rate: !!float 1e-4
        ent_coef: 0.0
        vf_coef: 0.5
        clip_range: 0.1
        target_kl: 0.03
        n_epochs: 10
        max_grad_norm: 0.5
        normalize: {norm_obs: true, norm_reward: true, clip_obs: 10.0, clip_reward: 1000.0}
        policy_kwargs: "dict(log_std_init=-3.0, net_arch=dict(pi=[64, 64], vf=[128, 128]), activation_fn=nn.Tanh, ortho_init=True)"
        residual: true
        # PD force feedback + static and ramp feedforward; the fill brakes at 0.9 of the
        # maximum deceleration (as at 6.5 deg): alone 0.14 % rmse (20 training-range seeds)
        prior: {k_p: !!float 1e-2, k_d: !!float 5e-4, brake_fraction: 0.9, rate_feedforward: true}

      WedgeClutchNearCritical-v0:
        n_envs: 16
        n_timesteps: !!float 1.5e6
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
        normalize: {norm_obs: true, norm_reward: true, clip_obs: 10.0, clip_reward: 1000.0}
        policy_kwargs: "dict(log_std_init=-2.0, net_arch=dict(pi=[64, 64], vf=[128, 128]), activation_fn=nn.Tanh, ortho_init=True)"
        residual: true

      WedgeClutchUnstable-v0:
        n_envs: 32
        n_timesteps: !!float 1e6
        policy: MlpPolicy
        n_steps: 256
        batch_size: 2048
        gamma: 0.99
        gae_lambda: 0.95
        learning_rate: !!float 1e-4
        ent_coef: 0.0
        vf_coef: 0.5
        clip_range: 0.1
        target_kl: 0.03
        n_epochs: 10
        max_grad_norm: 0.5
        normalize: {norm_obs: true, norm_reward: true, clip_obs: 10.0, clip_reward: 1000.0}
        policy_kwargs: "dict(log_std_init=-3.0, net_arch=dict(pi=[64, 64], vf=[128, 128]), activation_fn=nn.Tanh, ortho_init=True)"
        residual: true
        # the fill brakes at 0.9 of the maximum deceleration (at 0.5 it reached contact at
        # 6.5 deg only after t_fill): alone 0.8 % rmse
        prior: {k_p: !!float 1e-2, k_d: !!float 5e-4, brake_fraction: 0.9, rate_feedforward: true}

      WedgeClutchRandom-v0:
        n_envs: 32
        n_timesteps: !!float 1e6
        policy: MlpPolicy
        n_steps: 256
        batch_size: 2048
        gamma: 0.99
        gae_lambda: 0.95
        learning_rate: !!float 3e-4
        ent_coef: 0.0
        vf_coef: 0.5
        clip_range: 0.1
        target_kl: 0.05
        n_epochs: 10
        max_grad_norm: 0.5
        normalize: {norm_obs: true, norm_reward: true, clip_obs: 10.0, clip_reward: 1000.0}
        policy_kwargs: "dict(log_std_init=-2.5, net_arch=dict(pi=[64, 64], vf=[128, 128]), activation_fn=nn.Tanh, ortho_init=True)"
        frame_stack: 8
        residual: true
        # the angle is unknown: fill to the 9 deg contact angle, then creep at >= 60 rad/s until
        # the force sensor shows contact; PD feedback dominates the centre-of-range feedforward
        # (k_F of 8 deg, 0.12 is 1.25e-4 A/N; over the ranges the true one is -2.1e-4 .. 4.7e-4)
        prior: {k_p: !!float 2e-2, k_d: !!float 5e-4, brake_fraction: 0.9, fill_alpha_deg: 9.0, creep_speed: 60.0}

    # fast (issue 22, item 6): the plain WedgeClutch-v1 entry with 128 envs, minibatches of 256
    #   and 2 epochs (`python -m experiments.speed.bench_rl`, its FAST): 8192 decisions and 64
    #   gradient steps per rollout instead of 2048 and 40; 3x the decisions per second, and on
    #   validation seeds it reached 5 % and 2 % sooner than the plain entry in the same CPU time
    #   (docs/results/rl/throughput_learning.csv; one training seed). `--variant fast`.
    fast:
      WedgeClutch-v1:
        n_envs: 128
        n_timesteps: !!float 1.4e6
        policy: MlpPolicy
        n_steps: 64
        batch_size: 256
        gamma: 0.98
        gae_lambda: 0.95
        learning_rate: !!float 6e-4
        ent_coef: 0.0
        vf_coef: 0.5
        clip_range: 0.2
        n_epochs: 2
        max_grad_norm: 0.5
        use_sde: false
        normalize: {norm_obs: true, norm_reward: true, clip_obs: 10.0, clip_reward: 1000.0}
        policy_kwargs: "dict(log_std_init=-1.0, net_arch=dict(pi=[64, 64], vf=[128, 128]), activation_fn=nn.Tanh)"
        env_kwargs: {contact_start_prob: 0.3, w_pre: 1.0}
      # WedgeClutchRandom-v1 at the fast settings (issue 22, item 5 and the moonshot levers): the
      #   baseline of the Random-v1 variants below (history, wide-family, privileged-critic),
      #   which differ from it in one thing each and run at these settings to fit ~5-10 min on
      #   the shared cores.
      WedgeClutchRandom-v1: &fast_random
        n_envs: 128
        n_timesteps: !!float 1.2e6
        policy: MlpPolicy
        n_steps: 64
        batch_size: 256
        gamma: 0.98
        gae_lambda: 0.95
        learning_rate: !!float 6e-4
        ent_coef: 0.0
        vf_coef: 0.5
        clip_range: 0.2
        n_epochs: 2
        max_grad_norm: 0.5
        use_sde: false
        normalize: {norm_obs: true, norm_reward: true, clip_obs: 10.0, clip_reward: 1000.0}
        policy_kwargs: "dict(log_std_init=-1.0, net_arch=dict(pi=[64, 64], vf=[128, 128]), activation_fn=nn.Tanh)"
        env_kwargs: {contact_start_prob: 0.3}

    # history (issue 22, moonshot lever "history"): fast/WedgeClutchRandom-v1 with the last 8
    #   normalised observations (80 ms) as the policy's input (VecFrameStack; the exported policy
    #   carries frame_stack 8). The angle and friction are not observed: how the force answers
    #   the current over the last decisions is what could tell them apart.
    history:
      WedgeClutchRandom-v1:
        <<: *fast_random
        frame_stack: 8

    # history-long (issue 22, moonshot lever "longer training"): the history variant with twice
    #   the budget (2.4M decisions); history seed 0 was still improving at 1.2M.
    history-long:
      WedgeClutchRandom-v1:
        <<: *fast_random
        n_timesteps: !!float 2.4e6
        frame_stack: 8

    # history-long-lr-decay: history-long with the learning rate decaying linearly from 6e-4
    #   to 0 (lin_6e-4): with the constant rate the validation score of history-long swung late
    #   in the run (its eval_log); a decaying step may settle it.
    history-long-lr-decay:
      WedgeClutchRandom-v1:
        <<: *fast_random
        n_timesteps: !!float 2.4e6
        learning_rate: lin_6e-4
        frame_stack: 8

    # wide-family (issue 22, item 5 "train wider than you test"): fast/WedgeClutchRandom-v1
    #   trained on angles 5-11.5 deg and friction 0.07-0.15 (train_randomize: the training envs
    #   only; 0.15 is the plant's static friction mu_s, which mu_c may not exceed); every
    #   evaluation, the checkpoint choice and the exported policy keep the id's own family
    #   (6-10 deg, 0.10-0.14). The Random-v1 policies lose most at the ends of the angle range
    #   (5.5 and 11 deg lie outside the id's family): training there may hold them.
    wide-family:
      WedgeClutchRandom-v1:
        <<: *fast_random
        train_randomize: {alpha_deg: [5.0, 11.5], mu_c: [0.07, 0.15]}

    # privileged-critic (issue 22, moonshot lever "an asymmetric critic that sees the true
    #   parameters during training only"): fast/WedgeClutchRandom-v1 whose value network also
    #   reads the episode's true alpha_deg and mu_c (scaled to [-1, 1] over the id's ranges);
    #   the actor never does, nor the exported policy (agents/privileged.py). Training-only
    #   privileged information, as the issue allows; the row names it. A critic that knows the
    #   plant gives advantages that do not blame the actor for the plant it drew.
    privileged-critic:
      WedgeClutchRandom-v1:
        <<: *fast_random
        privileged_critic: {alpha_deg: [6.0, 10.0], mu_c: [0.10, 0.14]}
