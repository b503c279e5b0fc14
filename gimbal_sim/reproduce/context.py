"""What every study is given: where to write, how long to run, and its random streams."""

from __future__ import annotations

import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import TypeVar

import numpy as np

T = TypeVar("T")


@dataclass(frozen=True)
class StudyContext:
    """The run's settings as one study sees them.

    Attributes
    ----------
    study : str
        The study's name (part of every seed it draws).
    out : Path
        Folder the figures go to.
    quick : bool
        Shorter records (CI, a first look).
    seed : int
    progress : bool
        Show tqdm bars (on a terminal only).
    """

    study: str
    out: Path
    quick: bool
    seed: int
    progress: bool = False

    def pick(self, *, quick: T, full: T) -> T:
        """``quick`` or ``full``, by the run's mode."""
        return quick if self.quick else full

    def rng(self, stream: str) -> np.random.Generator:
        """A Generator for the named stream of this study: the same for the same seed.

        Seeded by (seed, crc32(study), crc32(stream)), so a study run alone
        (``--only``) draws exactly what it draws in the full run.
        """
        key = [self.seed, zlib.crc32(self.study.encode()), zlib.crc32(stream.encode())]
        return np.random.default_rng(np.random.SeedSequence(key))
