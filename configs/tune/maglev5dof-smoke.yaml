# A smoke tune (under 2 minutes on 2 cores): 4 trials of a tiny PPO on Maglev5DOF-v0, 2 seeds each, 2 rounds
# of 512 timesteps; ASHA stops the trailing half after the first round. `maglev tune --config` this file, then
# `maglev train --config runs/tune/maglev5dof-smoke/best.yaml`.
name: maglev5dof-smoke
train:
  name: maglev5dof-smoke
  env:
    id: Maglev5DOF-v0
    kwargs: {}
  num_envs: 8
  total_timesteps: 1024
  seed: 0
  ppo:
    n_steps: 32          # x 8 envs = 256 transitions per rollout
    batch_size: 64
    n_epochs: 4
    policy:
      net_arch: [32, 32]
  checkpoint_every: 512
  torch_threads: 1
  tensorboard: false
search:
  ppo.learning_rate: {kind: loguniform, low: 1.0e-4, high: 3.0e-3}
  ppo.n_epochs: {kind: int, low: 2, high: 6}
  ppo.policy.net_arch: {kind: choice, values: [[32, 32], [64, 64]]}
trials: 4
seeds: [0, 1]
rounds: 2
eval_episodes: 4
eval_seed: 10000
metric: mean_return
asha:
  grace_period: 1
  reduction_factor: 2
max_concurrent: 2
search_seed: 0
