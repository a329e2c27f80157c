# nuScenes -> Lyft on BEVFormer, Direct Transfer: trained on the source with the detection loss (focal + L1 after Hungarian
# matching) only; evaluated on source and target.   python tools/train.py configs/nusc2lyft_bevformer_dt.yaml
base: [model/bevformer_tiny.yaml, tasks/nusc2lyft.yaml]
data:
  input_size: [480, 800]   # BEVFormer-tiny's input (the task file's 256x704 is BEVDepth's)
