# Synthetic analogue of waymo -> nusc on CPU: the synthetic `waymo` rig is the source, `nusc` the target.
# The base of every configs/synthetic/waymo2nusc_*.yaml (after configs/model/cpu_tiny.yaml): the worlds, the
# loss shapes and the CPU schedule. Neutral: L_det only (λ_d = λ_ov = λ_p = 0), no previous frame; each
# run config adds its method (configs/synthetic/methods/).
# Make the worlds first: python tools/make_synthetic.py --out data/synthetic --preset demo --rigs waymo,nusc
data:
  source: {format: nuscenes, root: data/synthetic/waymo, version: v1.0-trainval, train_split: train, val_split: val}
  target: {format: nuscenes, root: data/synthetic/nusc, version: v1.0-trainval, train_split: train, val_split: val}
  reduced_decode: false    # full JPEG decodes: the synthetic result tables were made so (configs/tasks turn it on)
model:
  num_cameras: 0   # the synthetic waymo rig has 5 cameras, nusc/lyft 6
loss:
  depth_weight: 0.0        # DT and Oracle add λ_d, DG and UDGA λ_ov + λ_p (configs/synthetic/methods/dg.yaml)
  overlap: {form: expected, residual: rel, edge_tolerance: 0.0}   # at 8x20 depth cells every cell is next to an "edge": the edge mask removed all of L_ov
  photometric: {scale: 1.0}   # L_p at the full input (64x160): at 0.25 (16x40) it carried almost no signal (docs/results.md)
optim:
  lr: 1.0e-3
  warmup_iters: 50
train:
  epochs: 10
  log_interval: 10
  checkpoint_interval: 100
