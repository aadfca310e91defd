# The speed ramp: passive vs passive-damping vs LQR held at the start speed vs LQR scheduled along the ramp vs
# PPO, on the same seeded episodes of Maglev5DOFRamp-v0 (braking 16 -> 6 m/s; stable into slip-yaw divergence
# at about 9.3 m/s). ppo_model: `maglev train --config configs/ppo/maglev5dof-ramp.yaml`.
env:
  id: Maglev5DOFRamp-v0
  kwargs: {}
episodes: 20
seed: 10000
policies: [zero, passive-damping, lqr-held, lqr, ppo]
ppo_model: runs/maglev5dof-ramp/model.zip
scenarios:
  braking:
    description: >-
      Braking from 16 to 6 m/s in 5 s at zeta = 0.05 with a 3 mm clearance; the front magnets' equilibrium gap sinks from
      8.0 to 3.6 mm as the lift falls with the speed, and the open-loop abscissa rises from -0.48 to +10.3 1/s.
    kwargs: {}
history_episode: 0
