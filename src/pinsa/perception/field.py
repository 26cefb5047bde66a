"""Perception on the model station (``pinsa.sim.model``): measure the true field's cloud.

The model camera's frame is already the dough's cloud in the board frame, so there is nothing to
calibrate from markers (the camera's frame is the board's, placed where the station layout puts
the board) and nothing to segment: the state is ``measure`` of the cloud. Its H is taken at its
word (``height_se_m`` NaN, the paper's flat rule of ``pinsa.task``): the field is the truth, or
the truth with the noise the station file asks for, not a depth camera's estimate.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from pinsa.config import StationConfig
from pinsa.errors import InputError
from pinsa.perception.measure import measure
from pinsa.station.layout import T_world_board_from_config
from pinsa.types import Calibration, DoughCloud, DoughState, FieldFrame, Frame


class FieldPerception:
    """Frame -> calibration and state for the model station (module docstring).

    Attributes:
        calibration_source: what the loop records as the calibration's source: the station
            layout's board pose (no markers are looked for).
    """

    calibration_source = "layout"

    def __init__(self, config: StationConfig) -> None:
        self.config = config

    def calibrate(self, frame: Frame) -> Calibration:
        """The board pose of the station layout; the camera's frame is the board's."""
        _field(frame)
        return Calibration(np.eye(4), T_world_board_from_config(self.config.board), 0.0)

    def measure(
        self,
        frame: Frame,
        calibration: Calibration,
        rng: np.random.Generator,
        burst: Sequence[Frame] = (),
    ) -> DoughState:
        """``measure`` of the frame's cloud; a burst's other frames are not fused.

        The model station's H is taken at its word (no standard error), so the flat rule never
        asks it for a burst.

        Raises:
            InputError: a frame that is not the model camera's.
            PerceptionError: no dough cell above the board.
        """
        return measure(_field(frame), standard_error=False)


def _field(frame: Frame) -> DoughCloud:
    """The cloud of a model camera's frame."""
    if not isinstance(frame, FieldFrame) or frame.cloud is None:
        raise InputError(
            f"the model station's perception measures the model camera's frames, got a "
            f'{type(frame).__name__}; use [camera] backend = "model" with it'
        )
    return frame.cloud
