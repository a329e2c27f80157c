# Synthetic nusc2nusc_height, DG (paper text) with the truth-minimal L_ov: methods/dg.yaml's L_ov + L_p + extrinsic augmentation,
# no LiDAR depth, with the static-scene and far-side masks of methods/ovfix.yaml.   python tools/train.py configs/synthetic/nusc2nusc_height_dg_ovfix.yaml
base: [../model/cpu_tiny.yaml, tasks/nusc2nusc_height.yaml, methods/dg.yaml, methods/ovfix.yaml]
