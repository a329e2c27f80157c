# The paper-size BEVFormer (model.detector: bevformer), BEVFormer-tiny's layout: ResNet-50, a single-scale FPN
# on C5 (256 channels), 50x50 BEV queries over +-51.2 m, 3 encoder layers (TSA + SCA + FFN), 6 decoder layers,
# 900 object queries: 33.47M parameters, the paper's "BEVFormer-small (33.5M)" (docs/differences.md: BEVFormer's
# published small config, ResNet-101-DCN, multi-scale, 150x150 queries, is larger; its tiny config is the 33.5M one).
model:
  detector: bevformer
  backbone:
    depth: 50
    pretrained: null        # set to a local ImageNet .pth, e.g. checkpoints/resnet50-0676ba61.pth (nothing is downloaded)
    frozen_stages: 1        # BEVFormer-tiny freezes the stem and layer1
    num_stages: 4
  num_cameras: 6
  bev_range: 51.2
  z_range: [-5.0, 3.0]      # the pillar of each BEV query: 4 heights over [-5, 3] m
  head:
    tasks: [[0]]            # the classes detected (data.classes indices), flattened
  bevformer:
    embed_dims: 256
    num_heads: 8
    ffn_channels: 512
    num_levels: 1
    bev_size: 50
    pillar_points: 4
    encoder_layers: 3
    sca_points: 8
    tsa_points: 4
    temporal: false         # true: TSA on the previous key frame (needs data.load_prev: true)
    decoder_layers: 6
    num_queries: 900
    decoder_points: 4
data:
  input_size: [480, 800]    # BEVFormer-tiny's 800x450 input, padded to a multiple of 32
  batch_size: 1
  num_workers: 4
optim:
  lr: 2.0e-4
train:
  epochs: 24
