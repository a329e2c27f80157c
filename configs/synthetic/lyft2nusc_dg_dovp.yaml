# DG ablation (Tab. "ab_depth") on synthetic lyft2nusc, row "L_d + L_ov + L_p": LiDAR depth supervision
# (λ_d of the DT config) and both self-supervised depth constraints, no extrinsic (BEV rotation) augmentation,
# as the paper's row (it sits with "L_d", above the rows without LiDAR).
base: [../model/cpu_tiny.yaml, tasks/lyft2nusc.yaml, methods/dg.yaml]
loss:
  depth_weight: 3.0
data:
  augment:
    bev_rotation: [0.0, 0.0]
