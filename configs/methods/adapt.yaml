# Few-label adaptation of the real tasks (Sec. 3.4): fine-tune the DG base (train.init_checkpoint, named by
# each run config) on the target's few-label split. The split is tools/adapt.py --split (5pct, ...);
# data.few_label says how it is drawn (by frame, seed 0). A base of configs/*_{udga,fullft,adapter,ssf}.yaml.
adapters:
  preset: udga
  reduction: 8               # ~8.0M trainable on the R50 preset (the paper: 8.8M)
  lr_scaling: inverse_sqrt   # lr x (8.8M / trainable)^0.5: the trend of the paper's per-method grid search
data:
  train_domain: target
  load_prev: true            # the DG base's inputs (previous key frame and its depth) for every method, so that
model:
  prev_depth: true           # the baselines differ from UDGA in their method only
optim:
  lr: 2.0e-4
  warmup_iters: 100
train:
  epochs: 24
