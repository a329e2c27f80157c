# nuScenes -> Waymo "Adapter" baseline: the UDGA adapters without the depth constraints (no L_ov / L_p).
base: [model/bevdepth_r50.yaml, tasks/nusc2waymo.yaml, methods/adapt.yaml]
adapters:
  method: adapter
train:
  init_checkpoint: work_dirs/nusc2waymo_dg/latest.pt
  init_config: configs/nusc2waymo_dg.yaml
