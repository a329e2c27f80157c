# Synthetic nusc2nusc_height, Direct Transfer: BEVDepth with LiDAR depth supervision L_d only, trained on the
# source, no DG losses; stock BEVDepth augmentation (BEV rotation +-22.5 deg, scale, flips: the DG config's
# data.augment), no previous frame; evaluated on source and target.
base: nusc2nusc_height_dg.yaml
loss:
  depth_weight: 3.0
  overlap_weight: 0.0
  photometric_weight: 0.0
data:
  load_prev: false   # L_d needs no temporal pairs
model:
  prev_depth: false
