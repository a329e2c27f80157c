# nuScenes -> Waymo Oracle: the Direct Transfer recipe trained on Waymo's full train split.
#   python tools/train.py configs/nusc2waymo_oracle.yaml
base: [model/bevdepth_r50.yaml, tasks/nusc2waymo.yaml]
loss:
  depth_weight: 3.0   # λ_d, as DT
data:
  train_domain: target
