# The longer run: PPO on Maglev5DOF-v0 trained under domain randomisation and sensor noise, so that it holds
# up where a fixed-gain design does not. Randomised per episode: structural damping zeta in [0, 0.02]
# (nominal 0.01; the passive vehicle flutters over all of it), speed in [30, 42] m/s, the heave gap z0 in
# [9, 11] mm; Gaussian sensor noise of 1 % of each gap on every observation. About 25 minutes on 2 cores.
name: maglev5dof
env:
  id: Maglev5DOF-v0
  kwargs:
    randomize:
      zeta: [0.0, 0.02]
      speed: [30.0, 42.0]
      z0: [0.009, 0.011]
    observation_noise: 0.01
num_envs: 64
total_timesteps: 1500000
seed: 0
ppo:
  learning_rate: 3.0e-4
  n_steps: 64            # x 64 envs = 4096 transitions per rollout
  batch_size: 512
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy:
    net_arch: [64, 64]
    activation: tanh
    log_std_init: -1.0
checkpoint_every: 250000
torch_threads: 1
tensorboard: true
