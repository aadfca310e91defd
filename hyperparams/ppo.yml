# PPO hyperparameters for the RL Baselines3 Zoo (rl_zoo3), one entry per registered id: the same settings as
# `maglev train`'s demo configuration (configs/ppo/maglev5dof-demo.yaml), longer on Maglev5DOFSlipYaw-v0.
# Train one id with
#   python -m rl_zoo3.train --algo ppo --env Maglev5DOF-v0 --gym-packages maglev_env --conf-file hyperparams/ppo.yml
# (the zoo builds its own vector env of single envs, slower than `maglev train`'s native one).
Maglev5DOF-v0: &maglev
  n_envs: 32
  n_timesteps: !!float 3e5
  policy: "MlpPolicy"
  n_steps: 64
  batch_size: 256
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  learning_rate: !!float 3e-4
  policy_kwargs: "dict(net_arch=[64, 64], activation_fn=nn.Tanh, log_std_init=-1.0)"
Maglev5DOFSlipYaw-v0:  # (the slip-yaw divergence needs longer: 300k steps leave it short of its threshold)
  <<: *maglev
  n_timesteps: !!float 1e6
Maglev5DOFRamp-v0: *maglev
Maglev3DOF-v0: *maglev
Maglev3DOFDivergence-v0: *maglev
Maglev3DOFRamp-v0: *maglev
