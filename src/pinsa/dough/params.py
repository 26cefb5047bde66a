"""The ``[dough]`` section: the height field's grid, the initial dough and the material.

The hand that presses it is the ``[hand]`` section (``pinsa.dough.hand.HandParams``); the physics
that uses both is ``pinsa.dough.heightfield``.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class DoughParams:
    """The ``[dough]`` section of the station file: the model's grid, first dough and material.

    Attributes:
        cell_m: grid cell size.
        grid_extent_m: (xmin, xmax, ymin, ymax) of the grid, board frame; a whole number of cells.
        semi_major_m: range of the initial dome's long semi-axis.
        semi_minor_m: range of its short semi-axis.
        peak_m: range of its peak height.
        dome_exponent: profile ``(1 - r^2)^p`` of the dome (1 is a paraboloid, 0.5 an ellipsoid).
        lump_count: smooth random lumps added to the dome.
        lump_amplitude_m: lumps' heights are uniform in +-this.
        lump_sigma_m: range of the lumps' Gaussian widths.
        offset_radius_m: the dough's centre is uniform in a disc of this radius about the origin.
        spring_back: elastic recovery ``e``: a compressed cell ends at ``S + e (h - S)``.
        ring_width_m: width of each ring the displaced dough fills, nearest first.
        flow_width_m: how far from the contact patch dough moves and flows in one press.
        bulge_m: most a cell rises in one press (along the hand; less across it).
        axial_flow: in [0, 1): how much the displaced dough prefers to flow along the hand (u)
            rather than across it (0: the same in every direction).
        source_slope: a bulge stays below its nearest contact cell's height before the press by
            this much per unit of distance (so bulges do not form flat plateaus at the old peak).
        max_slope: yield slope of the dough (rise over run between neighbour cells); the fresh
            ball is settled to it, and worked dough flows until it holds.
        relax_iterations: relaxation sweeps after each press.
        relax_rate: share of a slope excess that flows per sweep, in (0, 0.5].
        initial_relax_iterations: most sweeps to settle a new dough to ``max_slope``.
    """

    cell_m: float = 0.002
    grid_extent_m: tuple[float, float, float, float] = (-0.2, 0.2, -0.2, 0.2)
    semi_major_m: tuple[float, float] = (0.070, 0.095)
    semi_minor_m: tuple[float, float] = (0.045, 0.065)
    peak_m: tuple[float, float] = (0.045, 0.060)
    dome_exponent: float = 0.9
    lump_count: int = 6
    lump_amplitude_m: float = 0.004
    lump_sigma_m: tuple[float, float] = (0.010, 0.025)
    offset_radius_m: float = 0.03
    spring_back: float = 0.15
    ring_width_m: float = 0.012
    flow_width_m: float = 0.04
    bulge_m: float = 0.008
    axial_flow: float = 0.95
    source_slope: float = 0.1
    max_slope: float = 2.0
    relax_iterations: int = 8
    relax_rate: float = 0.4
    initial_relax_iterations: int = 400

    def grid_shape(self) -> tuple[int, int]:
        """(ny, nx) of the grid."""
        x0, x1, y0, y1 = self.grid_extent_m
        return round((y1 - y0) / self.cell_m), round((x1 - x0) / self.cell_m)

    def validate(self) -> None:
        """Check every value is physically possible.

        Raises:
            ValueError: naming the offending field and what is allowed.
        """
        if not (0.0005 <= self.cell_m <= 0.01):
            raise ValueError(f"cell_m {self.cell_m} must be between 0.0005 and 0.01 m")
        x0, x1, y0, y1 = self.grid_extent_m
        if not (x0 < x1 and y0 < y1):
            raise ValueError("grid_extent_m must be (xmin, xmax, ymin, ymax) with min < max")
        for span, name in ((x1 - x0, "x"), (y1 - y0, "y")):
            n = span / self.cell_m
            if abs(n - round(n)) > 1e-6:
                raise ValueError(
                    f"grid_extent_m's {name} span {span} m is not a whole number of cells"
                )
        for name in ("semi_major_m", "semi_minor_m", "peak_m", "lump_sigma_m"):
            lo, hi = getattr(self, name)
            if not (0.0 < lo <= hi):
                raise ValueError(f"{name} must be a range (low, high) with 0 < low <= high")
        if self.semi_minor_m[1] > self.semi_major_m[1]:
            raise ValueError("semi_minor_m may not exceed semi_major_m")
        if self.peak_m[1] > 0.2:
            raise ValueError(f"peak_m {self.peak_m} is taller than 0.2 m")
        if not (0.1 <= self.dome_exponent <= 4.0):
            raise ValueError("dome_exponent must be between 0.1 and 4")
        if self.lump_count < 0 or self.lump_amplitude_m < 0:
            raise ValueError("lump_count and lump_amplitude_m must be >= 0")
        if self.lump_amplitude_m >= self.peak_m[0]:
            raise ValueError("lump_amplitude_m must be below the lowest peak_m")
        if self.offset_radius_m < 0:
            raise ValueError("offset_radius_m must be >= 0")
        reach = self.offset_radius_m + self.semi_major_m[1] + 0.02
        if reach > min(-x0, x1, -y0, y1):
            raise ValueError(
                f"grid_extent_m {self.grid_extent_m} cannot hold a dough {reach:.3f} m from the "
                "origin (offset_radius_m + semi_major_m + 0.02 m margin); enlarge the grid"
            )
        if not (0.0 <= self.spring_back < 1.0):
            raise ValueError(f"spring_back {self.spring_back} must be in [0, 1)")
        if not (self.cell_m <= self.ring_width_m <= self.flow_width_m <= 0.1):
            raise ValueError("need cell_m <= ring_width_m <= flow_width_m <= 0.1 m")
        if not (0.0 <= self.bulge_m <= 0.1):
            raise ValueError("bulge_m must be in [0, 0.1] m")
        if not (0.0 <= self.source_slope <= 10.0):
            raise ValueError("source_slope must be in [0, 10]")
        if not (0.0 <= self.axial_flow < 1.0):
            raise ValueError(f"axial_flow {self.axial_flow} must be in [0, 1)")
        if not (0.05 <= self.max_slope <= 10.0):
            raise ValueError("max_slope must be between 0.05 and 10")
        if self.relax_iterations < 0 or self.initial_relax_iterations < 0:
            raise ValueError("relax_iterations and initial_relax_iterations must be >= 0")
        if not (0.0 < self.relax_rate <= 0.5):
            raise ValueError("relax_rate must be in (0, 0.5] (above 0.5 the flow can go negative)")
