# SAC hyperparameters for the RL Baselines3 Zoo (rl_zoo3), one entry per registered id. Train one id with
#   python -m rl_zoo3.train --algo sac --env Maglev5DOF-v0 --gym-packages maglev_env --conf-file hyperparams/sac.yml
# 16 envs, two gradient steps per step of all 16 (200k transitions, 25k updates: about 4 minutes on one core).
# The entropy coefficient is fixed and small: the regulation rewards are of order 1e-4 a step, and SAC's
# automatic coefficient starts at 1, so exploration would swamp them for most of a run.
# What these settings reach on every id is in docs/baselines.md.
Maglev5DOF-v0: &maglev
  n_envs: 16
  n_timesteps: !!float 2e5
  policy: "MlpPolicy"
  learning_rate: !!float 3e-4
  buffer_size: 300000
  batch_size: 256
  learning_starts: 1000
  gamma: 0.99
  tau: 0.005
  train_freq: 1
  gradient_steps: 2
  ent_coef: !!float 1e-5
  policy_kwargs: "dict(net_arch=[64, 64])"
Maglev5DOFSlipYaw-v0: *maglev
Maglev5DOFRamp-v0: *maglev
Maglev3DOF-v0: *maglev
Maglev3DOFDivergence-v0: *maglev
Maglev3DOFRamp-v0: *maglev
