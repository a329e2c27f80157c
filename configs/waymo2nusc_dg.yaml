# Waymo -> nuScenes domain generalisation, the paper's recipe (Sec. 3.3, App. B): BEVDepth R50,
# trained on Waymo with L_ov + L_p and extrinsic (BEV rotation) augmentation, no LiDAR depth (L_d off);
# validated on Waymo and nuScenes.   python tools/train.py configs/waymo2nusc_dg.yaml
base: [model/bevdepth_r50.yaml, tasks/waymo2nusc.yaml, methods/dg.yaml]
