# nuScenes -> Waymo Direct Transfer: BEVDepth with LiDAR depth supervision L_d, no L_ov / L_p; stock BEVDepth
# augmentation (BEV rotation +-22.5 deg, scale, flips, as in the DG config), trained on nuScenes.   python tools/train.py configs/nusc2waymo_dt.yaml
base: nusc2waymo_dg.yaml
model:
  prev_depth: false
loss:
  depth_weight: 3.0
  overlap_weight: 0.0
  photometric_weight: 0.0
data:
  load_prev: false
