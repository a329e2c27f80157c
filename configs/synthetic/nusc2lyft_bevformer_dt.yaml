# Synthetic nusc -> lyft on BEVFormer, Direct Transfer: trained on the source with the detection loss (focal + L1 after Hungarian
# matching) only; evaluated on source and target.   python tools/train.py configs/synthetic/nusc2lyft_bevformer_dt.yaml
base: [../model/bevformer_cpu_tiny.yaml, tasks/nusc2lyft.yaml]
train:
  epochs: 40   # chosen on the source val split (stage bfselect: 10 epochs, 32x32 queries, lr 2e-4, 40 epochs)
