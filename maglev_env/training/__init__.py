"""PPO training with stable-baselines3 on the native vector env: typed configs, checkpoints, resume."""
