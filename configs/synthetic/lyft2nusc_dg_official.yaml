# Synthetic lyft2nusc, DG with the released code's recipe (configs/methods/dg_official.yaml: L_d + L_ov logits form, λ_p 0,
# focal depth normalisation, yaw copies, augmented camera frame) on cpu_tiny. Its weights are the released values;
# the released stage chooses λ_ov on the source val split (1, 0.2, 5: results/synthetic/relselect_<task>.json) and
# trains every released-recipe row at it (loss.overlap_weight=<λ>).   python tools/train.py configs/synthetic/lyft2nusc_dg_official.yaml
base: [../model/cpu_tiny.yaml, tasks/lyft2nusc.yaml, ../methods/dg_official.yaml]
model:
  depth_focal_constant: 62.0   # k = 1 on the synthetic lyft rig's median camera at the 64x160 input (61.9; CAM_BACK 58.9, CAM_FRONT_LEFT 67.8): the bins cover the same metres there as without normalisation
