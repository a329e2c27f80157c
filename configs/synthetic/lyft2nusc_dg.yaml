# Synthetic analogue of Lyft -> nuScenes: the synthetic `lyft` rig is the source, `nusc` the target.
# DG: L_ov + L_p + extrinsic (BEV rotation) augmentation, no LiDAR depth (L_d off). CPU budget:
# the quickstart trains DT, Oracle and DG with this schedule (docs/results.md: why these λ).
base: ../model/cpu_tiny.yaml
data:
  source: {format: nuscenes, root: data/synthetic/lyft, version: v1.0-trainval, train_split: train, val_split: val}
  target: {format: nuscenes, root: data/synthetic/nusc, version: v1.0-trainval, train_split: train, val_split: val}
  load_prev: true    # the previous key frame: temporal pairs of L_ov / L_p carry the ego motion's parallax (Sec. 3.3)
model:
  prev_depth: true   # depth of the previous frame (no grad) for the temporal L_ov
loss:
  depth_weight: 0.0
  overlap_weight: 5.0      # λ_ov on the *relative* residual |D_j - D*| / D* (scale-free; ~0.1 for a 10 % depth error)
  overlap: {form: expected, residual: rel, edge_tolerance: 0.0}   # at 8x20 depth cells every cell is next to an "edge": the edge mask removed all of L_ov
  photometric_weight: 10.0  # λ_p: chosen on the lyft2nusc source val split (docs/results.md, DG recipe candidates); 2 gave L_p 2 % of the depth net's gradient
  photometric: {scale: 1.0}   # L_p at the full input (64x160): at 0.25 (16x40) it carried almost no signal (docs/results.md)
optim:
  lr: 1.0e-3
  warmup_iters: 50
train:
  epochs: 10
  log_interval: 10
  checkpoint_interval: 100
