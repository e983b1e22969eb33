"""Vehicle and controller presets (installed as the data package ``quadsim.configs``)."""
