# PPO on Maglev5DOFRamp-v0: the vehicle brakes from 16 to 6 m/s in 5 s (zeta = 0.05, z0 = y0 = 10 mm, the
# same mass throughout); the passive vehicle is stable until about 9.3 m/s, then diverges in slip and yaw.
# About 2 minutes on 2 cores.
name: maglev5dof-ramp
env:
  id: Maglev5DOFRamp-v0
  kwargs: {}
num_envs: 32
total_timesteps: 300000
seed: 0
ppo:
  learning_rate: 3.0e-4
  n_steps: 64            # x 32 envs = 2048 transitions per rollout
  batch_size: 256
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy:
    net_arch: [64, 64]
    activation: tanh
    log_std_init: -1.0
checkpoint_every: 100000
torch_threads: 1
tensorboard: true
