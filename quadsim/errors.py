"""Public import path of :mod:`quadsim.foundation.errors` (ScenarioError and the problem types).

This module is that module: importing either gives the same object.
"""

import sys

from .foundation import errors as _module

sys.modules[__name__] = _module
