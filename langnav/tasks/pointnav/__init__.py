"""Point-goal navigation: the on-policy (PPO / DD-PPO) reference task."""
