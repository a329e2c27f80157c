# The fastest CPU detector: a truncated ResNet-18 (stem + layer1 + layer2, strides 4 and 8) at stride 8
# on 64x160 inputs (8x20 depth cells), a thin DepthNet and BEV trunk, 64x64 BEV at 1.6 m: 1.39M
# parameters (the full ResNet-18 trunk alone would be 11.2M), so checkpoints are ~5.6 MB (fp32).
# cpu_small.yaml's layout with these widths.
model:
  backbone:
    depth: 18
    pretrained: null
    out_stride: 8
    num_stages: 2           # stem + layer1 + layer2 (0.68M parameters); layer3/layer4 add 10.5M for 4x10 / 2x5 maps
    neck_channels: 24       # 2 levels x 24 = 48 channels at stride 8
  num_cameras: 6
  depth_bins: [2.0, 58.0, 1.0]
  context_channels: 24
  bev_range: 51.2
  bev_resolution: 1.6
  depthnet:
    mid_channels: 48
    num_res_blocks: 1
    aspp_channels: 24
    aspp_dilations: [1, 2, 3]
  bev_encoder:
    channels: [32, 64, 96]
    blocks: [1, 1, 1]
    strides: [1, 2, 2]
    neck_channels: 32
  head:
    shared_channels: 32
    head_channels: 32
    nms_radius: [2.0]       # metres; BEVDepth's car value 4 is a squared distance
data:
  input_size: [64, 160]     # the network input; the model is built for it
  batch_size: 2
  num_workers: 2
train:
  device: cpu
