# The CPU BEVFormer for the synthetic world (model.detector: bevformer): a truncated ResNet-18 (stem + layer1 +
# layer2, stride 8) on 64x160 inputs, a single-scale FPN of 64 channels, 16x16 BEV queries over +-51.2 m, one
# encoder layer, two decoder layers, 50 object queries.
model:
  detector: bevformer
  backbone:
    depth: 18
    pretrained: null
    frozen_stages: -1
    num_stages: 2
  num_cameras: 6
  bev_range: 51.2
  z_range: [-5.0, 3.0]
  head:
    tasks: [[0]]
  bevformer:
    embed_dims: 64
    num_heads: 4
    ffn_channels: 128
    dropout: 0.0
    num_levels: 1
    bev_size: 16
    pillar_points: 4
    encoder_layers: 1
    sca_points: 4
    tsa_points: 4
    decoder_layers: 2
    num_queries: 50
    decoder_points: 4
    max_per_sample: 100
data:
  input_size: [64, 160]
  batch_size: 2
  num_workers: 2
train:
  device: cpu
