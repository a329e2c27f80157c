# Synthetic nusc2nusc_height, Oracle: the Direct Transfer recipe trained on the target's full train split.
base: [../model/cpu_tiny.yaml, tasks/nusc2nusc_height.yaml]
loss:
  depth_weight: 3.0   # λ_d, as DT
data:
  train_domain: target
