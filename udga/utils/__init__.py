"""Small shared utilities: logging setup and seeding."""

from udga.utils.logging import get_logger, setup_logging
from udga.utils.seed import seed_everything, seed_worker

__all__ = ["get_logger", "setup_logging", "seed_everything", "seed_worker"]
