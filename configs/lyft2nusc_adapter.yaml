# Lyft -> nuScenes "Adapter" baseline: the UDGA adapters without the depth constraints (no L_ov / L_p).
base: [model/bevdepth_r50.yaml, tasks/lyft2nusc.yaml, methods/adapt.yaml]
adapters:
  method: adapter
train:
  init_checkpoint: work_dirs/lyft2nusc_dg/latest.pt
  init_config: configs/lyft2nusc_dg.yaml
