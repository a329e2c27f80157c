"""Pictures, drawn with OpenCV and trimesh from arrays (no model, no dataset, no config):

- ``frame.py``: one sample's multi-view images with projected boxes, its BEV plot, predicted depth
  next to the LiDAR depth and a ``.glb`` scene (``render_sample`` runs a given model on a batch);
- ``charts.py``: the results' scatter plots and curves with interval bands.

Import from the module that defines a name (``from udga.drawing.frame import draw_bev``).
"""
