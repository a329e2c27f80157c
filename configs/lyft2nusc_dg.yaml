# Lyft -> nuScenes domain generalisation, the paper's recipe (Sec. 3.3, App. B): BEVDepth R50,
# trained on Lyft with L_ov + L_p and extrinsic (BEV rotation) augmentation, no LiDAR depth (L_d off);
# validated on Lyft and nuScenes.   python tools/train.py configs/lyft2nusc_dg.yaml
base: [model/bevdepth_r50.yaml, tasks/lyft2nusc.yaml, methods/dg.yaml]
