"""Experiments: many simulations planned, run resumably and summarised.

Sweeps (:mod:`.sweep`, values in the grammar of :mod:`.values`), gain tuning (:mod:`.tuning`)
with its objectives (:mod:`.objectives`), tuning studies (:mod:`.study`) and the statistics of
repeated runs (:mod:`.statistics`).
"""
