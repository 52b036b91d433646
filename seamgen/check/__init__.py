"""`seamgen check`: time a run, check the timed trajectory (limits, speed, wrist, tracking,
continuous collision), fill metrics.json and the gates.

Modules: `stage` (check_run, check_trajectory, update_metrics), `samples` (the per-sample
checks), `collisions` (the continuous collision checks on seamgen.collision.certify)."""

from seamgen.check.collisions import check_collisions
from seamgen.check.samples import Failure, bead_profile, check_samples, reference_errors, spans, speed_profile
from seamgen.check.stage import CheckResult, check_run, check_trajectory
from seamgen.collision.scene import CUTOFF_M
from seamgen.gates import LIMIT_RTOL

__all__ = ["CUTOFF_M", "LIMIT_RTOL", "CheckResult", "Failure", "check_collisions", "check_run", "check_samples",
           "check_trajectory", "bead_profile", "reference_errors", "spans", "speed_profile"]
