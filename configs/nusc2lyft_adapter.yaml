# nuScenes -> Lyft "Adapter" baseline: the UDGA adapters without the depth constraints (no L_ov / L_p).
base: [model/bevdepth_r50.yaml, tasks/nusc2lyft.yaml, methods/adapt.yaml]
adapters:
  method: adapter
train:
  init_checkpoint: work_dirs/nusc2lyft_dg/latest.pt
  init_config: configs/nusc2lyft_dg.yaml
