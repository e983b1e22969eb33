"""Public import path of :mod:`quadsim.plant.model` (plugins read VehicleParams and the state
order).

This module is that module: importing either gives the same object.
"""

import sys

from .plant import model as _module

sys.modules[__name__] = _module
