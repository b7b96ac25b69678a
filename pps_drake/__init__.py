"""pps_drake: the Peri-Personal Space Graph of Juett & Kuipers, simulated in Drake."""

__version__ = "0.1.0"
