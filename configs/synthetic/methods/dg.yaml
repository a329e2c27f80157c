# DG on the synthetic worlds (cpu_tiny): the depth constraints L_ov + L_p on spatial and temporal view pairs,
# no LiDAR depth (the task's λ_d = 0), extrinsic (BEV rotation) augmentation (the default data.augment).
# A base of configs/synthetic/*_dg*.yaml and of the adaptation configs that keep the constraints.
data:
  load_prev: true    # the previous key frame: temporal pairs of L_ov / L_p carry the ego motion's parallax (Sec. 3.3)
model:
  prev_depth: true   # depth of the previous frame (no grad) for the temporal L_ov
loss:
  overlap_weight: 5.0       # λ_ov on the *relative* residual |D_j - D*| / D* (scale-free; ~0.1 for a 10 % depth error)
  photometric_weight: 10.0  # λ_p: chosen on the lyft2nusc source val split (docs/results.md, DG recipe candidates); 2 gave L_p 2 % of the depth net's gradient
