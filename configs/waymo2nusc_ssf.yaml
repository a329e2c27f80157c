# Waymo -> nuScenes SSF baseline: per-channel scale and shift on the frozen DG base.
base: [model/bevdepth_r50.yaml, tasks/waymo2nusc.yaml, methods/dg.yaml, methods/adapt.yaml]
adapters:
  method: ssf
loss:
  self_supervised_on_unlabelled: true   # L_ov / L_p also on the unlabelled target frames; L_det on the few labelled ones
train:
  init_checkpoint: work_dirs/waymo2nusc_dg/latest.pt
  init_config: configs/waymo2nusc_dg.yaml
