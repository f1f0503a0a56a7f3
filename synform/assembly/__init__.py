"""Configuration -> the core: turns a validated scenario into the plain parameter objects and
core objects (agent specs, clocks, links) both shells run. The only place that reads the
scenario schema on the core's behalf.
"""

from synform.assembly.links import *  # noqa: F403
from synform.assembly.robots import *  # noqa: F403
from synform.assembly.world import *  # noqa: F403
