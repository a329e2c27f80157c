# Synthetic waymo -> nusc, UDGA: LEDA adapters on the frozen DG base, fine-tuned on a few target labels with the depth
# constraints (L_ov + L_p) kept on.   python tools/adapt.py --config configs/synthetic/waymo2nusc_udga.yaml --split 5pct
base: [../model/cpu_tiny.yaml, tasks/waymo2nusc.yaml, methods/dg.yaml, methods/adapt.yaml]
adapters:
  method: adapter
train:
  init_checkpoint: work_dirs/synthetic/waymo2nusc_dg/latest.pt   # the DG run's checkpoint (tools/adapt.py --base overrides it)
  init_config: configs/synthetic/waymo2nusc_dg.yaml               # the command that makes it: python tools/train.py <this>
