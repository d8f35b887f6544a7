# A first recipe search (experiments tune --space THIS_FILE): DDPG's learning rates, batch
# size and soft-update rate around --preset's values. One dotted config field a line, with
# one distribution: loguniform, uniform, randint [low, high) or choice.
ddpg.actor_lr: {loguniform: [1.0e-4, 1.0e-3]}
ddpg.critic_lr: {loguniform: [1.0e-4, 1.0e-3]}
ddpg.batch_size: {choice: [128, 256, 512]}
ddpg.tau: {uniform: [0.01, 0.1]}
