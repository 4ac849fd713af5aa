"""The measures every result is given under: three counts, each weighed three ways (issue 20).

The counts (core.metrics): the voxels observed (F u E, the paper's), the full voxels (F, the
surfaces seen) and the voxels above the terrain (F u E without the voxel centres below the
ground, which the view cones sweep but no camera on the ground could see). The ways:
- per metre driven: the paper's Fig. 4 (voxels observed per metre, the first measure: the
  verdicts the report gave before issue 20);
- at a spent battery: the count itself. The paper's stopping rule runs every robot until its
  battery cannot pay for a move, so with the same battery for every strategy the count is what
  the battery bought; it grows with the team's battery, so it compares strategies, not teams;
- per metre of battery spent (energy_m: distance + turn_energy x turning): the count as a rate
  again, one that charges the turns in place that per metre driven gets for free.

Each measure is a runs.csv column (experiments.results) and a summary.csv pair (its mean and
standard error).
"""

from dataclasses import dataclass

PER_METRE, AT_BATTERY, PER_ENERGY = 'per metre driven', 'at a spent battery', \
    'per metre of battery'


@dataclass(frozen=True)
class Measure:
    """One measure. key: its runs.csv column; count: what is counted; basis: one of PER_METRE,
    AT_BATTERY, PER_ENERGY; digits: the decimals a table gives it."""

    key: str
    count: str
    basis: str
    digits: int

    @property
    def what(self):
        """Return the measure in words, e.g. 'full voxels per metre driven'."""
        return f'{self.count} {self.basis}'

    @property
    def rate(self):
        """Return whether the measure is a rate (per metre), not a count."""
        return self.basis != AT_BATTERY


OBSERVED, FULL, TERRAIN = 'voxels observed', 'full voxels', 'voxels above the terrain'
MEASURES = (
    Measure('voxels_per_metre', OBSERVED, PER_METRE, 2),
    Measure('voxels_observed', OBSERVED, AT_BATTERY, 0),
    Measure('voxels_per_energy', OBSERVED, PER_ENERGY, 2),
    Measure('full_voxels_per_metre', FULL, PER_METRE, 2),
    Measure('voxels_full', FULL, AT_BATTERY, 0),
    Measure('full_voxels_per_energy', FULL, PER_ENERGY, 2),
    Measure('terrain_voxels_per_metre', TERRAIN, PER_METRE, 2),
    Measure('voxels_above_terrain', TERRAIN, AT_BATTERY, 0),
    Measure('terrain_voxels_per_energy', TERRAIN, PER_ENERGY, 2),
)
PAPER = MEASURES[0]  # the paper's Fig. 4, and the report's verdicts before issue 20
BY_KEY = {m.key: m for m in MEASURES}
