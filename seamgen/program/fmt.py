"""The formatting core every post-processor shares: numbers with '.' as the decimal
separator and a fixed number of digits (never the locale), controller names (sanitised,
at most 24 characters, unique) and frames as X Y Z A B C (mm, deg)."""

from __future__ import annotations

import math
import re

import numpy as np

from seamgen.geometry.rotations import matrix_rpy, rpy_matrix
from seamgen.units import from_deg, from_mm, to_deg, to_mm

MAX_NAME = 24  # KRL: file name = DEF name = DEFDAT name, at most 24 characters
POS_DIGITS = 3  # mm
ANGLE_DIGITS = 4  # deg
# a few KRL keywords a generated name must not be (KRL is case-insensitive)
KEYWORDS = frozenset("""AND ANIN ANOUT B_AND B_NOT B_OR B_EXOR BOOL BRAKE CASE CHAR CIRC CIRC_REL CONST CONTINUE
DECL DEF DEFAULT DEFDAT DEFFCT DELAY DO ELSE END ENDDAT ENDFCT ENDFOR ENDIF ENDLOOP ENDSWITCH ENDWHILE EXIT
EXOR EXT EXTFCT FALSE FOR GLOBAL GOTO HALT IF IMPORT INTERRUPT INT IS LIN LIN_REL LOOP MAXIMUM MINIMUM NOT OR
PTP PTP_REL PUBLIC REAL REPEAT RESUME RETURN SEC SIGNAL STRUC SWITCH THEN TO TRIGGER TRUE UNTIL WAIT WHEN
WHILE MAIN""".split())


def num(x: float, digits: int = POS_DIGITS) -> str:
    """Fixed-point with '.' (locale independent); -0.000 is written 0.000."""
    x = float(x)
    if not math.isfinite(x):
        raise ValueError(f"cannot write a non-finite number ({x}) into a robot program")
    s = f"{x:.{digits}f}"
    if float(s) == 0.0:
        s = f"{0.0:.{digits}f}"
    return s


def pos(x_m: float) -> str:
    """Metres -> millimetres, POS_DIGITS decimals."""
    return num(to_mm(x_m), POS_DIGITS)


def ang(x_rad: float) -> str:
    """Radians -> degrees, ANGLE_DIGITS decimals."""
    return num(to_deg(float(x_rad)), ANGLE_DIGITS)


def sanitize_name(raw: str, prefix: str = "P", max_len: int = MAX_NAME) -> str:
    """A controller identifier: upper case A-Z 0-9 _, no leading digit, not a keyword,
    at most max_len characters."""
    s = re.sub(r"[^A-Za-z0-9_]+", "_", str(raw)).strip("_").upper()
    s = re.sub(r"_+", "_", s)
    if not s or s[0].isdigit() or s in KEYWORDS:
        s = f"{prefix}_{s}" if s else prefix
    s = s[:max_len].rstrip("_") or prefix
    if s in KEYWORDS:
        s = (prefix + "_" + s)[:max_len]
    return s


def unique_names(raws, prefix: str = "P", max_len: int = MAX_NAME, taken=()) -> list[str]:
    """sanitize_name for each, made unique (case-insensitive) by a numeric suffix that
    keeps the result within max_len."""
    used = {t.upper() for t in taken}
    out = []
    for raw in raws:
        base = sanitize_name(raw, prefix, max_len)
        name, k = base, 2
        while name.upper() in used:
            suffix = f"_{k}"
            name = base[: max_len - len(suffix)] + suffix
            k += 1
        used.add(name.upper())
        out.append(name)
    return out


def abc_from_matrix(R) -> tuple[float, float, float]:
    """A, B, C (rad) with R = Rz(A)·Ry(B)·Rx(C) (intrinsic Z-Y'-X'')."""
    c, b, a = matrix_rpy(np.asarray(R, float)[:3, :3])
    return float(a), float(b), float(c)


def matrix_from_abc(a: float, b: float, c: float) -> np.ndarray:
    """Inverse of abc_from_matrix (rad)."""
    return rpy_matrix([c, b, a])


def frame_values(T) -> tuple[float, float, float, float, float, float]:
    """(X, Y, Z in m, A, B, C in rad) of a 4x4 pose."""
    T = np.asarray(T, float)
    a, b, c = abc_from_matrix(T[:3, :3])
    return float(T[0, 3]), float(T[1, 3]), float(T[2, 3]), a, b, c


def frame_matrix(x_mm: float, y_mm: float, z_mm: float, a_deg: float, b_deg: float, c_deg: float) -> np.ndarray:
    """The 4x4 pose (m) of a frame written as X, Y, Z (mm), A, B, C (deg): the inverse of
    frame_values in program units."""
    T = np.eye(4)
    T[:3, :3] = matrix_from_abc(*from_deg([a_deg, b_deg, c_deg]))
    T[:3, 3] = from_mm(np.array([x_mm, y_mm, z_mm]))
    return T
