"""Policy levels: networks (manager + worker) and the PPO/GAE losses both levels share."""
