# nusc2lyft domain generalisation, the released code's recipe (configs/methods/dg_official.yaml: L_d + L_ov logits form, no
# L_p, focal depth normalisation with the released c = 400, yaw copies); the paper's text is configs/nusc2lyft_dg.yaml.
#   python tools/train.py configs/nusc2lyft_dg_official.yaml
base: [model/bevdepth_r50.yaml, tasks/nusc2lyft.yaml, methods/dg_official.yaml]
