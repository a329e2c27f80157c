# waymo2nusc domain generalisation, the released code's recipe (configs/methods/dg_official.yaml: L_d + L_ov logits form, no
# L_p, focal depth normalisation with the released c = 400, yaw copies); the paper's text is configs/waymo2nusc_dg.yaml.
#   python tools/train.py configs/waymo2nusc_dg_official.yaml
base: [model/bevdepth_r50.yaml, tasks/waymo2nusc.yaml, methods/dg_official.yaml]
