"""pps_drake: the Peri-Personal Space Graph of Juett & Kuipers, simulated in Drake."""

from pps_drake.processes import end_with_parent

__version__ = "0.1.0"

# A worker process (graph builds, parallel trials) imports the package first: from then on
# it ends when its parent does, however the parent ended.
end_with_parent()
