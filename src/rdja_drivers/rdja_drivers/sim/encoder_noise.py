"""Encoder noise beyond the quantisation: what a simulated drive's encoder adds to the shaft angle it counts.

Each motor encoder reads the shaft angle plus Gaussian noise of ``sigma`` counts RMS (a plant file's
``nonideal.encoder_noise``: interpolation error and edge jitter), then counts it as a real encoder would
(:meth:`~rdja_drivers.sim.drive.SimDrive.sync` takes the floor). The noise comes from one seeded generator,
so a run with the same seed and the same SYNCs reads the same noise.
"""

from __future__ import annotations

import math
import random
from collections.abc import Sequence

__all__ = ["EncoderNoise"]


class EncoderNoise:
    """Seeded Gaussian noise on the shaft angles the drives sample at SYNC."""

    def __init__(self, sigma_counts: Sequence[float], counts_per_rev: Sequence[int], seed: int) -> None:
        if len(sigma_counts) != len(counts_per_rev):
            raise ValueError(f"one noise level per encoder: {len(sigma_counts)} for {len(counts_per_rev)}")
        for s in sigma_counts:
            if not (math.isfinite(s) and s >= 0.0):
                raise ValueError(f"encoder noise must be finite and >= 0 counts RMS, got {s}")
        #: RMS noise of each shaft angle, rad.
        self.sigma = tuple(s * 2.0 * math.pi / c for s, c in zip(sigma_counts, counts_per_rev, strict=True))
        self._random = random.Random(seed)

    def read(self, theta: Sequence[float]) -> list[float]:
        """The shaft angles ``theta`` (rad) as the encoders see them: each plus its noise, rad."""
        gauss = self._random.gauss
        return [t + gauss(0.0, s) if s > 0.0 else t for t, s in zip(theta, self.sigma, strict=True)]
