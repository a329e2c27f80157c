# A low mount for the rig matrix: every nusc camera 0.4 m lower (see nusc_height.yaml for the shift keys).
name: nusc_low
base: nusc
shift: {z: -0.4}
