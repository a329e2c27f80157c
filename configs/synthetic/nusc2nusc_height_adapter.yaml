# Synthetic nusc2nusc_height, "Adapter" baseline: the same adapters as UDGA without the depth constraints (no L_ov / L_p).
base: [../model/cpu_tiny.yaml, tasks/nusc2nusc_height.yaml, methods/adapt.yaml]
adapters:
  method: adapter
train:
  init_checkpoint: work_dirs/synthetic/nusc2nusc_height_dg/latest.pt   # the DG run's checkpoint (tools/adapt.py --base overrides it)
  init_config: configs/synthetic/nusc2nusc_height_dg.yaml               # the command that makes it: python tools/train.py <this>
