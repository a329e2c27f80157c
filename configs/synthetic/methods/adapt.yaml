# Few-label adaptation on the synthetic worlds: fine-tune the DG base (train.init_checkpoint, named by each
# run config) on the target's few-label split. The split is tools/adapt.py --split (5pct, ...); data.few_label
# says how it is drawn (by frame, seed 0). A base of configs/synthetic/*_{udga,fullft,adapter,ssf}.yaml.
adapters:
  preset: udga
data:
  train_domain: target
  load_prev: true    # the DG base's inputs (previous key frame and its depth) for every method, so that
model:
  prev_depth: true   # the baselines differ from UDGA in their method only
optim:
  lr: 1.0e-3
  warmup_iters: 10
train:
  epochs: 40
