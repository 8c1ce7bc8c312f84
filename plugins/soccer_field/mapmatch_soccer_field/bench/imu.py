"""The attitude sensor of the bench (``--imu DEG``): what an IMU with the head's joint angles
reads of the camera's tilt and roll each frame, as a NAO's (or any humanoid's) software hands
it to the localiser.

A reading is the frame's true attitude off by one constant bias per run (the IMU's drift and
the head's calibration) and white noise per frame, each of 1-σ ``DEG / √2`` per axis. The
same errors feed the tracker (sequence mode) and the single-frame locator.
"""

from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np

__all__ = ["imu_errors", "imu_readings"]


def imu_errors(seed: int, frames: int, imu_deg: float) -> np.ndarray:
    """The readings' errors of a run, frame by frame.

    Parameters
    ----------
    seed : int
        The run's seed (the errors depend on it alone).
    frames : int
        Frames of the run.
    imu_deg : float
        Total 1-σ per axis, degrees: half the variance a constant bias, half white noise.

    Returns
    -------
    ndarray, shape (frames, 2)
        Tilt and roll errors, degrees.
    """
    gen = np.random.default_rng([seed, 0x1A0])
    sd = imu_deg / math.sqrt(2.0)
    bias = gen.normal(0.0, sd, 2)
    return bias + gen.normal(0.0, sd, (frames, 2))


def imu_readings(match: Sequence[Any], cfg: Any) -> list[np.ndarray | None]:
    """Per frame of ``match``, the reading ``(tilt_deg, roll_deg)``: the frame's true
    attitude plus :func:`imu_errors`; all None without ``cfg.imu_deg``."""
    if cfg.imu_deg is None:
        return [None] * len(match)
    err = imu_errors(cfg.seed, len(match), cfg.imu_deg)
    return [np.array([f.tilt_deg, f.roll_deg]) + e for f, e in zip(match, err)]
