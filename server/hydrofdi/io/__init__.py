"""Recording I/O: MCAP files of rig samples. The public names are those of ``hydrofdi.io.mcap``."""

from hydrofdi.io.mcap import *  # noqa: F403 - the package's public API is mcap's
from hydrofdi.io.mcap import __all__  # noqa: F401
