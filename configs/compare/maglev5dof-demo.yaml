# The comparison of `make demo`: passive vs passive-damping vs LQR vs PPO (the demo run's policy) on the
# nominal scenario only; `compare/maglev5dof.yaml` adds the randomised-noisy one.
env:
  id: Maglev5DOF-v0
  kwargs: {}
episodes: 20
seed: 10000
policies: [zero, passive-damping, lqr, ppo]
ppo_model: runs/maglev5dof-demo/model.zip
scenarios:
  nominal:
    description: The paper's flutter-prone operating point (zeta = 0.01, z0 = y0 = 10 mm, 36 m/s), exact sensors.
    kwargs: {}
history_episode: 0
