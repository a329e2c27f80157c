# Few-label adaptation of BEVFormer (the appendix's "UDGA on BEVFormer"): fine-tune the Direct Transfer base
# (train.init_checkpoint, named by each run config) on the target's few-label split (tools/adapt.py --split 50pct
# or 100pct) with the detection loss only: BEVFormer has no depth head, so no L_d, L_ov, L_p. The adapters are
# Eq. 11's LayerNorm bottlenecks beside the FFNs of the encoder and the decoder, hidden width 10 x 256.
adapters:
  preset: adapter_t          # linear down, linear up (a Linear block's projections are linear anyway)
  reduction: 1
  hidden_multiplier: 10      # hidden 2560: 11.83M adapter parameters on the 33.47M preset (the paper: 12.2M, 36 %)
  linear_norm: layer         # LN(x) in front of φ_down (Eq. 11)
  targets: [encoder, decoder]
  adapter_targets:
    encoder: {types: [FeedForward]}
    decoder: {types: [FeedForward]}
data:
  train_domain: target
optim:
  lr: 2.0e-4
  warmup_iters: 100
train:
  epochs: 24
