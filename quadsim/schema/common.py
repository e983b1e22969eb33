"""Public import path of :mod:`quadsim.foundation.fields` (the field types of controller specs).

This module is that module: importing either gives the same object.
"""

import sys

from ..foundation import fields as _module

sys.modules[__name__] = _module
