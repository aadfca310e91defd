# The demo run (`make demo`): a short PPO on Maglev5DOF-v0 at the paper's flutter-prone operating point
# (zeta = 0.01, z0 = y0 = 10 mm; the passive vehicle's abscissa is +1.15 1/s). About a minute of training on 2 cores.
name: maglev5dof-demo
env:
  id: Maglev5DOF-v0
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
    log_std_init: -1.0   # initial exploration of about 0.37 of the actuator limit
checkpoint_every: 100000
torch_threads: 1
tensorboard: true
