"""The dough model: a plasto-elastic height field, the hand that presses it, and their parameters.

Hardware-neutral: strategies, learning and the simulator all use it, and it imports none of them.
``DoughParams`` (the ``[dough]`` section: grid, initial dough, material) and ``HandParams`` (the
``[hand]`` section: the hand's shape and tilt) parametrise a ``Dough``; ``Dough.from_cloud`` builds
one from a measured cloud, ``Dough.random`` a fresh ball, ``Dough.press`` applies one press.
"""

from pinsa.dough.hand import HandParams, HandProfile, hand_profile
from pinsa.dough.heightfield import Dough, PressEffect, press_yaw_rad, principal_axis
from pinsa.dough.params import DoughParams

__all__ = [
    "Dough",
    "DoughParams",
    "HandParams",
    "HandProfile",
    "PressEffect",
    "hand_profile",
    "press_yaw_rad",
    "principal_axis",
]
