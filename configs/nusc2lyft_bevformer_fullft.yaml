# nuScenes -> Lyft on BEVFormer, Full FT: every parameter of the Direct Transfer model fine-tuned on the few labels
# (detection loss only).   python tools/adapt.py --config configs/nusc2lyft_bevformer_fullft.yaml --split 50pct
base: [model/bevformer_tiny.yaml, tasks/nusc2lyft.yaml, methods/adapt_bevformer.yaml]
adapters:
  method: full_ft
data:
  input_size: [480, 800]   # BEVFormer-tiny's input (the task file's 256x704 is BEVDepth's)
train:
  init_checkpoint: work_dirs/nusc2lyft_bevformer_dt/latest.pt   # the DT run's checkpoint (tools/adapt.py --base overrides it)
  init_config: configs/nusc2lyft_bevformer_dt.yaml               # the command that makes it: python tools/train.py <this>
