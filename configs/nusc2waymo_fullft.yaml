# nuScenes -> Waymo Full FT baseline: every parameter of the DG model fine-tuned on the few labels.
base: [model/bevdepth_r50.yaml, tasks/nusc2waymo.yaml, methods/dg.yaml, methods/adapt.yaml]
adapters:
  method: full_ft
loss:
  self_supervised_on_unlabelled: true   # L_ov / L_p also on the unlabelled target frames; L_det on the few labelled ones
train:
  init_checkpoint: work_dirs/nusc2waymo_dg/latest.pt
  init_config: configs/nusc2waymo_dg.yaml
