# Synthetic nusc -> lyft, Full FT baseline: every parameter of the DG model fine-tuned on the few labels.
base: [../model/cpu_tiny.yaml, tasks/nusc2lyft.yaml, methods/dg.yaml, methods/adapt.yaml]
adapters:
  method: full_ft
optim:
  lr: 2.0e-4   # Full FT's learning rate (methods/adapt.yaml's 1e-3 is the adapters')
train:
  init_checkpoint: work_dirs/synthetic/nusc2lyft_dg/latest.pt   # the DG run's checkpoint (tools/adapt.py --base overrides it)
  init_config: configs/synthetic/nusc2lyft_dg.yaml               # the command that makes it: python tools/train.py <this>
