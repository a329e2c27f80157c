# An SUV-like mount for the rig matrix: every nusc camera 0.9 m higher and pitched 3 degrees down.
name: nusc_suv
base: nusc
shift: {z: 0.9, pitch: 3.0}
