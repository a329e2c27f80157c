# Synthetic waymo -> nusc, Direct Transfer: BEVDepth with LiDAR depth supervision L_d only, trained on the source, no DG
# losses; stock BEVDepth augmentation (BEV rotation +-22.5 deg, scale, flips: the DG config's data.augment),
# no previous frame; evaluated on source and target.
base: [../model/cpu_tiny.yaml, tasks/waymo2nusc.yaml]
loss:
  depth_weight: 3.0   # λ_d
