# nuScenes -> Lyft Oracle: the Direct Transfer recipe trained on Lyft's full train split.
#   python tools/train.py configs/nusc2lyft_oracle.yaml
base: [model/bevdepth_r50.yaml, tasks/nusc2lyft.yaml]
loss:
  depth_weight: 3.0   # λ_d, as DT
data:
  train_domain: target
