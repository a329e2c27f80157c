# Synthetic lyft2nusc, "ours": the released recipe (configs/methods/dg_official.yaml) + the scaled camera vector + the
# three geometry maps, with the logits L_ov at λ_ov 1. Every choice was made on the source val split, never the target:
# λ_ov (relselect_lyft2nusc.json), the maps (the map screen on the strongest DT, seed 0) and the L_ov form (the logits one
# against the truth-minimal one, seed 0); released_lyft2nusc.json, the row "ours: ...". The released stage trains it as
# the row dg_ours (udga.results.rows.OURS); tests/test_quickstart_plan.py checks that this file is that row's recipe.
#   python tools/train.py configs/synthetic/lyft2nusc_dg_ours.yaml
base: [../model/cpu_tiny.yaml, tasks/lyft2nusc.yaml, ../methods/dg_official.yaml]
model:
  depth_focal_constant: 62.0   # k = 1 on the synthetic lyft rig's median camera at the 64x160 input (61.9; CAM_BACK 58.9, CAM_FRONT_LEFT 67.8): the bins cover the same metres there as without normalisation
  depthnet:
    camera_norm: scaled   # unit-free input intrinsics, no BatchNorm statistics on the camera vector
    geometry_maps: [ground_depth, inverse_focal, plucker]   # udga/models/geometry_maps.py
loss:
  overlap_weight: 1   # λ_ov of the logits form, chosen on the source val (relselect_lyft2nusc.json)
