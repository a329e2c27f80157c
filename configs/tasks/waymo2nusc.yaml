# The Waymo -> nuScenes task, the base of every configs/waymo2nusc_*.yaml (after configs/model/bevdepth_r50.yaml):
# the datasets, the source's input size, the loss shapes and the schedule (App. B). Neutral: L_det only
# (λ_d = λ_ov = λ_p = 0), no previous frame; each run config adds its method (configs/methods/).
data:
  source: {format: waymo, root: data/waymo, version: training, train_split: training, val_split: validation, waymo_frame_step: 5}
  target: {format: nuscenes, root: data/nuscenes, version: v1.0-trainval, train_split: train, val_split: val}
  input_size: [320, 704]   # the source's resolution (App. B); the model is built for it
  reduced_decode: true     # JPEGs decoded at 1/2 (1/4, 1/8) where the resize allows: same geometry, pixels
                           # slightly off a full decode + resize, faster loading (docs/benchmarks.md); off in configs/synthetic
model:
  num_cameras: 0          # Waymo has 5 cameras, nuScenes 6: the model accepts any count
loss:
  depth_weight: 0.0        # DT and Oracle add λ_d, DG and UDGA λ_ov + λ_p (configs/methods/dg.yaml)
  overlap: {form: distribution}   # L_ov's form wherever λ_ov > 0
optim:
  lr: 2.0e-4               # AdamW, 24 epochs (App. B)
train:
  epochs: 24
