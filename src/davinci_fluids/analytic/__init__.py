"""Closed-form solutions (THEORY.md §4)."""

from davinci_fluids.analytic.channel import (
    free_end_plug_width,
    monotone_profile,
    parabolic_half_width,
    parabolic_plug_acceleration,
    parabolic_plug_velocity,
    parabolic_profile,
    paraboloid_plug_radius,
    paraboloid_plug_velocity,
    power_law_half_width,
)

__all__ = [
    "free_end_plug_width",
    "monotone_profile",
    "parabolic_half_width",
    "parabolic_plug_acceleration",
    "parabolic_plug_velocity",
    "parabolic_profile",
    "paraboloid_plug_radius",
    "paraboloid_plug_velocity",
    "power_law_half_width",
]
