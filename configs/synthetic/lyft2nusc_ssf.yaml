# Synthetic lyft2nusc, SSF baseline: per-channel scale and shift on the frozen DG base.
base: [../model/cpu_tiny.yaml, tasks/lyft2nusc.yaml, methods/dg.yaml, methods/adapt.yaml]
adapters:
  method: ssf
train:
  init_checkpoint: work_dirs/synthetic/lyft2nusc_dg/latest.pt   # the DG run's checkpoint (tools/adapt.py --base overrides it)
  init_config: configs/synthetic/lyft2nusc_dg.yaml               # the command that makes it: python tools/train.py <this>
