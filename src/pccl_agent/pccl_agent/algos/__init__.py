"""Off-policy actor-critic learners (DDPG, TD3, SAC), one a file, built from dimensions."""
