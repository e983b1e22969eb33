"""Public import path of :mod:`quadsim.foundation.jit` (the decorator of plugin laws).

This module is that module: importing either gives the same object.
"""

import sys

from .foundation import jit as _module

sys.modules[__name__] = _module
