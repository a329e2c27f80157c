# Synthetic waymo -> nusc, Direct Transfer: BEVDepth with LiDAR depth supervision L_d only, no DG losses; stock
# BEVDepth augmentation (BEV rotation +-22.5 deg, scale, flips: the DG config's data.augment), no previous frame.
base: waymo2nusc_dg.yaml
loss:
  depth_weight: 3.0
  overlap_weight: 0.0
  photometric_weight: 0.0
data:
  load_prev: false   # L_d needs no temporal pairs
model:
  prev_depth: false
