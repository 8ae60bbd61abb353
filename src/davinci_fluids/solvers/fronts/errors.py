"""The refusal of front tracking: what it cannot represent exactly is an error, never ignored."""

from __future__ import annotations

from davinci_fluids.errors import ConfigError


class FrontTrackingUnsupported(ConfigError):
    """A configuration or an evolution that front tracking cannot represent exactly.

    Raised on the key ``run.method`` with advice to use the grid solver.
    """

    def __init__(self, message: str) -> None:
        super().__init__("run.method", f'{message}; use method = "grid"')
