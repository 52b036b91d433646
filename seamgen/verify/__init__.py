"""`seamgen verify`: read a program back, run it as the controller would, check it like
`seamgen check` and compare it with the checked run it was exported from (verify.json)."""

from seamgen.verify.stage import (MAX_PRINTED, SUFFIXES, Blend, LinSegment, VerifyResult, Violation, _ptp_eval,
                                  _ptp_profile, _tcp_speed, beads, cartesian_solutions, interpret, program_chain,
                                  read_program, verify_image, verify_program)

__all__ = ["MAX_PRINTED", "SUFFIXES", "Blend", "LinSegment", "VerifyResult", "Violation", "beads", "cartesian_solutions",
           "interpret", "program_chain", "read_program", "verify_image", "verify_program"]
