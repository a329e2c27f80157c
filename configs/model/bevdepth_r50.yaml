# The paper's detector: BEVDepth with ResNet-50 at 256x704, 112 depth bins, 128x128 BEV.
model:
  backbone:
    depth: 50
    pretrained: null        # set to a local ImageNet .pth, e.g. checkpoints/resnet50-0676ba61.pth
    frozen_stages: 0        # BEVDepth freezes the stem
    out_stride: 16
    neck_channels: 128      # SECOND-FPN: 4 levels x 128 = 512 channels at stride 16
  num_cameras: 6
  depth_bins: [2.0, 58.0, 0.5]
  context_channels: 80
  bev_range: 51.2
  bev_resolution: 0.8
  z_range: [-5.0, 3.0]
  depthnet:
    mid_channels: 512
    num_res_blocks: 3
    aspp_channels: 256
  bev_encoder:
    channels: [160, 320, 640]
    blocks: [2, 2, 2]
    strides: [1, 2, 2]
    neck_channels: 64
  head:
    tasks: [[0]]
    heads: {reg: [2, 2], height: [1, 2], dim: [3, 2], rot: [2, 2]}
    shared_channels: 64
    head_channels: 64
    nms_radius: [2.0]       # metres; BEVDepth's car value 4 is a squared distance
data:
  input_size: [256, 704]   # the network input; the model is built for it
  batch_size: 8
  num_workers: 4
optim:
  lr: 2.0e-4
train:
  epochs: 24
