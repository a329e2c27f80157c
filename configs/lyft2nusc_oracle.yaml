# Lyft -> nuScenes Oracle: the Direct Transfer recipe trained on nuScenes's full train split.
#   python tools/train.py configs/lyft2nusc_oracle.yaml
base: [model/bevdepth_r50.yaml, tasks/lyft2nusc.yaml]
loss:
  depth_weight: 3.0   # λ_d, as DT
data:
  train_domain: target
