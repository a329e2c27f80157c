# nuScenes -> Lyft on BEVFormer, Oracle: the Direct Transfer recipe trained on the target's full train split.
#   python tools/train.py configs/nusc2lyft_bevformer_oracle.yaml
base: [model/bevformer_tiny.yaml, tasks/nusc2lyft.yaml]
data:
  train_domain: target
  input_size: [480, 800]   # BEVFormer-tiny's input (the task file's 256x704 is BEVDepth's)
