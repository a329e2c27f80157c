# nusc2waymo domain generalisation, the released code's recipe (configs/methods/dg_official.yaml: L_d + L_ov logits form, no
# L_p, focal depth normalisation with the released c = 400, yaw copies); the paper's text is configs/nusc2waymo_dg.yaml.
#   python tools/train.py configs/nusc2waymo_dg_official.yaml
base: [model/bevdepth_r50.yaml, tasks/nusc2waymo.yaml, methods/dg_official.yaml]
