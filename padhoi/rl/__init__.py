"""RL experts: PPO + adversarial motion prior (SB3), evaluation, the experts and rollouts stages."""
