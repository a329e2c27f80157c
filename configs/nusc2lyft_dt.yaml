# nuScenes -> Lyft Direct Transfer: BEVDepth with LiDAR depth supervision L_d, no L_ov / L_p; stock BEVDepth
# augmentation (BEV rotation +-22.5 deg, scale, flips, as in the DG config), trained on nuScenes.   python tools/train.py configs/nusc2lyft_dt.yaml
base: [model/bevdepth_r50.yaml, tasks/nusc2lyft.yaml]
loss:
  depth_weight: 3.0   # λ_d
