"""Training: stage 1 (intention network, PPO with imitation) and stage 2 (PNSE)."""
