# nuScenes -> Waymo domain generalisation, the paper's recipe (Sec. 3.3, App. B): BEVDepth R50,
# trained on nuScenes with L_ov + L_p and extrinsic (BEV rotation) augmentation, no LiDAR depth (L_d off);
# validated on nuScenes and Waymo.   python tools/train.py configs/nusc2waymo_dg.yaml
base: [model/bevdepth_r50.yaml, tasks/nusc2waymo.yaml, methods/dg.yaml]
