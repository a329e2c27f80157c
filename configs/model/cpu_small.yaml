# A CPU-sized detector for the synthetic world: ResNet-18 at stride 8, 96x256 input, 64x64 BEV.
model:
  backbone:
    depth: 18
    pretrained: null
    out_stride: 8
    neck_channels: 32       # 4 levels x 32 = 128 channels at stride 8 (12x32 cells)
  num_cameras: 6
  depth_bins: [2.0, 58.0, 1.0]
  context_channels: 32
  bev_range: 51.2
  bev_resolution: 1.6
  depthnet:
    mid_channels: 64
    num_res_blocks: 1
    aspp_channels: 32
    aspp_dilations: [2, 4, 6]
  bev_encoder:
    channels: [32, 64, 128]
    blocks: [1, 1, 1]
    strides: [1, 2, 2]
    neck_channels: 32
  head:
    shared_channels: 32
    head_channels: 32
    nms_radius: [2.0]       # metres; BEVDepth's car value 4 is a squared distance
data:
  input_size: [96, 256]    # the network input; the model is built for it
  batch_size: 2
  num_workers: 2
train:
  device: cpu
