"""The plant and its surroundings: rigid-body model, integrators, rotors, sensors, wind, and
the reference trajectories the vehicle is asked to fly. Compiled per-step functions with no
knowledge of controllers or scenarios.
"""
