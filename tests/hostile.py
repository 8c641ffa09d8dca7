"""Hostile files for tests: a checkpoint whose unpickling would run a shell command."""

import os


class Payload:
    """What an attacker pickles: unpickling it runs ``touch MARKER``."""

    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return os.system, (f"touch {self.marker}",)


def malicious_checkpoint(path, marker, **fields):
    """A torch.save file with `fields` and a payload that creates `marker` if it is ever unpickled."""
    import torch

    torch.save({**fields, "payload": Payload(marker)}, path)
    return path
