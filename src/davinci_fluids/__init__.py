"""davinci-fluids: exact plug-flow simulation of da Vinci fluids."""

from davinci_fluids._version import __version__

__all__ = ["__version__"]
