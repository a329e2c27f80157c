# DG ablation (Tab. "ab_depth") on synthetic lyft2nusc, row "L_ov": the overlap depth constraint alone,
# no photometric loss, no extrinsic (BEV rotation) augmentation, no LiDAR depth.
base: [../model/cpu_tiny.yaml, tasks/lyft2nusc.yaml, methods/dg.yaml]
loss:
  photometric_weight: 0.0
data:
  augment:
    bev_rotation: [0.0, 0.0]
