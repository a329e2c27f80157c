# DG, the recipe the authors' released code trains (github SAITPublic/UDGA, branch master:
# configs/udga/bevssl3sup_lyf_to_nus_cls1_d60_pc400_L1_extaug.py, models/detectors/bevssl_unsupdepth.py), beside the
# paper's text (methods/dg.yaml); docs/differences.md has the table. A base of configs/*_dg_official.yaml.
loss:
  depth_weight: 3.0          # L_d stays on (released dbg=False: loss_depth is always added); λ_d the DT configs' (the released 100 weighs a mean over all bins and cells)
  overlap_weight: 1.0        # λ_ov: the released ssl_weight 1.0
  overlap: {form: logits}    # SmoothL1 of per-bin logits moved into the neighbour's frustum (get_stereo_depth_loss)
  photometric_weight: 0.0    # λ_p 0: the released L_p samples RGB at the argmax depth with integer indices, so no gradient reaches the network
  pairs: {temporal: false}   # the released L_ov has spatial pairs only
data:
  augment: {yaw_copies: 1}   # LyftYawAug naug=1: every frame again, its ego frame yawed by -90, 90 or 180 degrees (images unchanged)
model:
  depth_normalization: focal # the bins hold d * k (pixel_const), lifted to d / k (the released code divides twice: d / k^2)
  depthnet: {camera_frame: augmented}  # the DepthNet's camera vector sees the yawed / augmented extrinsics
