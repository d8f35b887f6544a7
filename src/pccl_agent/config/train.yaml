# A train config (sections as in `train --print-config`); the paper's dense PCCL defaults.
# Used by train.launch.py; any field may be overridden with --set section.field=value.
train:
  epochs: 3000
  episodes_per_epoch: 10
  eval_every: 100
  eval_goals: 100
  seed: 0
  arm_mode: kinematic
  buffer_size: 5000000
task:
  reward: dense
curriculum:
  kind: power
  e0: 0.15
  em: 0.05
  decay_epochs: 1000
  alpha: 0.8
