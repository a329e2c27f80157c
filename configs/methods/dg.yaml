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
  # loss.photometric.scale stays at its default 0.25 here (64x176 of the 256x704 input). Measured on synthetic
  # frames rendered at 256x704 through the training augmentation: L_p is lowest at the true depth in 6 of 6
  # frames at 0.25 and 5 of 6 at 1.0 (udga.diagnostics.photometric_scale_probe(input_hw=(256, 704), stride=16,
  # frames=6)). The CPU configs (configs/synthetic/) use 1.0 at their 64x160 input, where 0.25 (16x40) finds
  # the true depth in 8 % of the frames (results/synthetic/notes.md).
