"""`seamgen check`: time a run, check the timed trajectory (limits, speed, wrist, tracking,
continuous collision), fill metrics.json and the gates."""

from seamgen.check.stage import CUTOFF_M, CheckResult, Failure, check_run, check_trajectory

__all__ = ["CUTOFF_M", "CheckResult", "Failure", "check_run", "check_trajectory"]
