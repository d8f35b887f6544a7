# Parameters of pccl_curriculum's curriculum_node: the defaults of ScheduleConfig
# (pccl_curriculum/schedules.py), i.e. the paper's dense-reward setup. The paper's sparse-reward
# setup is e0: 0.25, decay_epochs: 2500. tests/unit/test_schedules.py keeps this file and the
# dataclass in step. Use it with:
#   python -m pccl_curriculum.curriculum_node --ros-args --params-file config/curriculum.yaml
# "/**/curriculum_node" matches the node in any namespace (one arm per namespace).
/**/curriculum_node:
  ros__parameters:
    kind: power        # power | linear | exponential | step | constant (the fixed-em baseline) | adaptive
    e0: 0.15           # initial precision (m and rad) at epoch 0
    em: 0.05           # final precision, reached at decay_epochs and kept after (not in the paper)
    decay_epochs: 1000 # the paper's s
    alpha: 0.8         # exponent of the power schedule
    steps: 5           # plateaus above em for kind "step"
    adaptive_target: 0.5  # adaptive: training success over the window that earns a tighter epsilon
    adaptive_window: 10   # adaptive: epochs at one epsilon before it may tighten
    adaptive_factor: 0.8  # adaptive: epsilon *= this at each tightening (floored at em)
