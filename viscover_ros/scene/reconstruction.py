"""What a reconstruction file holds once read: points and, when the format has them, cameras."""

from dataclasses import dataclass

import numpy as np


@dataclass
class Cameras:
    """The cameras of a reconstruction, in the reconstruction's frame.

    centres: (C, 3) float64; up: (C, 3) unit image-up axes; forward: (C, 3) unit optical axes.
    """

    centres: np.ndarray
    up: np.ndarray
    forward: np.ndarray

    def __len__(self):
        return len(self.centres)

    def as_array(self):
        """Return (C, 9) float64: centre, up, forward."""
        return np.hstack([self.centres, self.up, self.forward])

    @classmethod
    def from_array(cls, arr):
        """Build from the (C, 9) layout of ``as_array``."""
        arr = np.asarray(arr, dtype=np.float64).reshape(-1, 9)
        return cls(arr[:, 0:3].copy(), arr[:, 3:6].copy(), arr[:, 6:9].copy())

    def transformed(self, rotation, scale, translation):
        """Return the cameras under x -> scale * rotation @ x + translation."""
        return Cameras(scale * self.centres @ rotation.T + translation,
                       self.up @ rotation.T, self.forward @ rotation.T)


@dataclass
class Reconstruction:
    """Points and (optionally) cameras as read from a file. points: (N, 3) float64."""

    points: np.ndarray
    cameras: Cameras | None
    source: str
