"""Imitation from one demonstration: the embedding reward (a VecEnvWrapper) and PPO training."""
