# DG ablation (Tab. "ab_depth") on synthetic lyft2nusc, row "L_ov + L_p": both depth constraints,
# no extrinsic (BEV rotation) augmentation, no LiDAR depth. (Row "L_d" is lyft2nusc_dt.yaml, row
# "L_ov + L_p + ext aug" is lyft2nusc_dg.yaml.)
base: [../model/cpu_tiny.yaml, tasks/lyft2nusc.yaml, methods/dg.yaml]
data:
  augment:
    bev_rotation: [0.0, 0.0]
