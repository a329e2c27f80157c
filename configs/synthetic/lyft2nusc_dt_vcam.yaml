# Synthetic lyft2nusc, an EVALUATION config for a Direct Transfer checkpoint (zero target labels, ours): a virtual
# camera resamples every nusc camera about its principal point to the input focal length of the lyft camera in the
# same position (the source rig's fx at the 64x160 input: its native fx x 160 / 1920, configs/rigs/lyft.yaml), and
# the depth cells that show mostly padding lift no context. Do not train with it: mask_padding_context would also
# act on the training crops, and that is not the DT recipe.
#   python tools/eval.py --config configs/synthetic/lyft2nusc_dt_vcam.yaml --checkpoint DT/latest.pt
#   (stage: python tools/reproduce.py zerolabel --tasks lyft2nusc --seeds 0 1 2, with BatchNorm recalibration)
base: [../model/cpu_tiny.yaml, tasks/lyft2nusc.yaml]
loss:
  depth_weight: 3.0   # λ_d (as configs/synthetic/lyft2nusc_dt.yaml)
model:
  mask_padding_context: true   # the zoom-out of a longer target focal length pads the input; nothing is lifted from there
data:
  target:
    virtual_focal:   # channel -> focal length in network-input pixels: lyft's 1150 / 1050 / 1000 px native over 12
      CAM_FRONT: 95.83333333
      CAM_FRONT_LEFT: 87.5
      CAM_FRONT_RIGHT: 87.5
      CAM_BACK: 83.33333333
      CAM_BACK_LEFT: 87.5
      CAM_BACK_RIGHT: 87.5
