# Waymo -> nuScenes "Adapter" baseline: the UDGA adapters without the depth constraints (no L_ov / L_p).
base: [model/bevdepth_r50.yaml, tasks/waymo2nusc.yaml, methods/adapt.yaml]
adapters:
  method: adapter
train:
  init_checkpoint: work_dirs/waymo2nusc_dg/latest.pt
  init_config: configs/waymo2nusc_dg.yaml
