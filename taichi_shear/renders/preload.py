"""What every drawing worker needs, imported once by the process the workers are forked from
(multiprocessing's fork server, started by jobs.DrawingPool): matplotlib on the Agg backend,
scipy's solvers for the narrow bands, and the figures' own modules."""
from ..model.narrow import band  # noqa: F401 - scipy, for the narrow bands
from . import animation, laws, linear, maps, phase  # noqa: F401
from .common import pyplot

pyplot()
