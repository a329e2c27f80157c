# DG, the method of the paper's real tasks (Sec. 3.3): the depth constraints L_ov + L_p on spatial and
# temporal view pairs, no LiDAR depth (the task's λ_d = 0), extrinsic (BEV rotation) augmentation (the
# default data.augment). A base of configs/*_dg.yaml and of the adaptation configs that keep the constraints.
data:
  load_prev: true          # the previous key frame: temporal pairs of L_ov / L_p (Sec. 3.3)
model:
  prev_depth: true         # depth of the previous frame (no grad) for the temporal L_ov
loss:
  overlap_weight: 30.0     # λ_ov for the distribution form (issue 6's starting point)
  photometric_weight: 2.0  # λ_p
