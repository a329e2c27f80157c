# nuScenes -> Lyft UDGA: LEDA adapters on the frozen DG base, fine-tuned on a
# few-label Lyft split with the depth constraints on.   python tools/adapt.py --config configs/nusc2lyft_udga.yaml --split 5pct
base: [model/bevdepth_r50.yaml, tasks/nusc2lyft.yaml, methods/dg.yaml, methods/adapt.yaml]
adapters:
  method: adapter
loss:
  self_supervised_on_unlabelled: true   # L_ov / L_p also on the unlabelled target frames; L_det on the few labelled ones
train:
  init_checkpoint: work_dirs/nusc2lyft_dg/latest.pt
  init_config: configs/nusc2lyft_dg.yaml
