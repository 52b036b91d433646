"""Program assembly and time parameterisation: Cartesian passes (approach, seam, retreat)
timed with TOPP-RA, PTP moves with Ruckig, sampled at the interpolation cycle."""

from seamgen.motion.assembly import CartesianPass, MotionError, Program, PtpMove, build_program
from seamgen.motion.timing import Limits, time_program
from seamgen.motion.trajectory import Trajectory

__all__ = ["CartesianPass", "Limits", "MotionError", "Program", "PtpMove", "Trajectory", "build_program", "time_program"]
