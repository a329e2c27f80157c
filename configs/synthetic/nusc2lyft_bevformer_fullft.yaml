# Synthetic nusc -> lyft on BEVFormer, Full FT: every parameter of the Direct Transfer model fine-tuned on the few labels
# (detection loss only).   python tools/adapt.py --config configs/synthetic/nusc2lyft_bevformer_fullft.yaml --split 50pct
base: [../model/bevformer_cpu_tiny.yaml, tasks/nusc2lyft.yaml, methods/adapt_bevformer.yaml]
adapters:
  method: full_ft
train:
  init_checkpoint: work_dirs/synthetic/nusc2lyft_bevformer_dt/latest.pt   # the DT run's checkpoint (tools/adapt.py --base overrides it)
  init_config: configs/synthetic/nusc2lyft_bevformer_dt.yaml               # the command that makes it: python tools/train.py <this>
