"""Fast tensor ops, each with a slow reference beside it."""

from udga.ops.deform_attn import deformable_attention, deformable_attention_reference, level_starts
from udga.ops.voxel_pool import flat_cell_index, quick_cumsum_pool, voxel_pool, voxel_pool_reference

__all__ = ["voxel_pool", "voxel_pool_reference", "quick_cumsum_pool", "flat_cell_index", "deformable_attention",
           "deformable_attention_reference", "level_starts"]
