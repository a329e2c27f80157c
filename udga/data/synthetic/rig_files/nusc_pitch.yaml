# The paper's CARLA "Pitch" target: every nusc camera pitched 5 degrees down (see nusc_height.yaml for the shift keys).
name: nusc_pitch
base: nusc
shift: {pitch: 5.0}
