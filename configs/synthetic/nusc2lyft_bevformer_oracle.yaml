# Synthetic nusc -> lyft on BEVFormer, Oracle: the Direct Transfer recipe trained on the target's full train split.
#   python tools/train.py configs/synthetic/nusc2lyft_bevformer_oracle.yaml
base: [../model/bevformer_cpu_tiny.yaml, tasks/nusc2lyft.yaml]
data:
  train_domain: target
train:
  epochs: 40   # chosen on the source val split (stage bfselect: 10 epochs, 32x32 queries, lr 2e-4, 40 epochs)
