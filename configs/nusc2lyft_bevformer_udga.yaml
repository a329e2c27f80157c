# nuScenes -> Lyft on BEVFormer, UDGA ("Ours"): Eq. 11's LayerNorm adapters beside the encoder and decoder FFNs of the frozen
# Direct Transfer base, fine-tuned on the few labels with the detection loss only (no depth constraints: the
# appendix).   python tools/adapt.py --config configs/nusc2lyft_bevformer_udga.yaml --split 50pct
base: [model/bevformer_tiny.yaml, tasks/nusc2lyft.yaml, methods/adapt_bevformer.yaml]
adapters:
  method: adapter
data:
  input_size: [480, 800]   # BEVFormer-tiny's input (the task file's 256x704 is BEVDepth's)
train:
  init_checkpoint: work_dirs/nusc2lyft_bevformer_dt/latest.pt   # the DT run's checkpoint (tools/adapt.py --base overrides it)
  init_config: configs/nusc2lyft_bevformer_dt.yaml               # the command that makes it: python tools/train.py <this>
