"""Navigation-graph world: scans, their precomputed arrays and the sources they come from."""

from langnav.world.connectivity import load_scan, load_world, parse_connectivity, write_connectivity
from langnav.world.scan import Scan
from langnav.world.world import World

__all__ = ["Scan", "World", "load_scan", "load_world", "parse_connectivity", "write_connectivity"]
