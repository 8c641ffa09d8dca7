"""Helpers around transformers."""

from contextlib import contextmanager


@contextmanager
def quiet_transformers():
    """Silence transformers' load reports and progress bars inside the block."""
    from transformers.utils import logging

    level = logging.get_verbosity()
    logging.set_verbosity_error()
    logging.disable_progress_bar()
    try:
        yield
    finally:
        logging.set_verbosity(level)
        logging.enable_progress_bar()
