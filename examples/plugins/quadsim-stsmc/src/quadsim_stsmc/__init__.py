"""quadsim-stsmc: a super-twisting sliding mode controller for quadsim, installed as a plugin.

quadsim loads :class:`~quadsim_stsmc.controller.SuperTwisting` through the entry-point group
``quadsim.controllers`` (see ``pyproject.toml``); scenarios then use ``type: stsmc``.
"""

from .controller import STSMCSpec, SuperTwisting, stsmc_law

__all__ = ["STSMCSpec", "SuperTwisting", "stsmc_law"]
__version__ = "0.1.0"
