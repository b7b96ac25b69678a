"""The ``pps-drake`` commands, one module each, every one with ``add(commands)``, its
parser, and ``run(args)``, its work; ``pps_drake.cli`` gathers them."""
