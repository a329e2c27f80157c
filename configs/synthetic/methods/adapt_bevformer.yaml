# Few-label adaptation of the synthetic BEVFormer: fine-tune the Direct Transfer base (train.init_checkpoint, named
# by each run config) on the target's few-label split (tools/adapt.py --split 50pct or 100pct), detection loss only
# (no depth head). Adapters: Eq. 11's LayerNorm bottlenecks beside the encoder and decoder FFNs, hidden 10 x C.
adapters:
  preset: adapter_t
  reduction: 1
  hidden_multiplier: 10
  linear_norm: layer
  targets: [encoder, decoder]
  adapter_targets:
    encoder: {types: [FeedForward]}
    decoder: {types: [FeedForward]}
data:
  train_domain: target
optim:
  lr: 1.0e-3
  warmup_iters: 10
train:
  epochs: 40
