"""Small shared utilities: logging setup, seeding (``seed_everything``, ``seed_worker``); the submodules
``files`` (``write_json``, ``sha256_file``), ``markdown`` (``markdown_table``) and ``tensors`` (``denormalize``,
``parameter_counts``, torch) are imported by name, so that importing ``udga.utils`` stays light."""

from udga.utils.logging import get_logger, setup_logging
from udga.utils.seed import seed_everything, seed_worker

__all__ = ["get_logger", "setup_logging", "seed_everything", "seed_worker"]
