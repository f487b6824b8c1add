"""Training scripts: Stable-Baselines3 on the dgenv environments (see train/README.md)."""
