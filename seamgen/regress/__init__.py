"""`seamgen regress`: every example cell replayed with its shipped policy (rollout -> check
-> export every format -> verify) and compared with cells/<name>/expected.json."""

from seamgen.regress.stage import (EXPECTED, CellResult, Row, compare, default_tol, failing_figures, regress,
                                   regress_cell, updated_expected)

__all__ = ["EXPECTED", "CellResult", "Row", "compare", "default_tol", "failing_figures", "regress", "regress_cell",
           "updated_expected"]
