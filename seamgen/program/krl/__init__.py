"""KUKA KRL post-processor (KSS 8.x): a main program and one subprogram per seam, each a
NAME.src + NAME.dat pair. PTP to axis targets (E6AXIS) and to the pre-points (E6POS with
S and T from the checked joint solution), LIN with C_DIS while sealing, the gun switched
by path-synchronous TRIGGER WHEN DISTANCE lines. What is written and read, and what is
assumed: docs/formats/krl.md.

Two styles of the same motion: expert KRL (`PTP XP1`, `$VEL.CP=..`) and, with
inline_forms=True, the teach pendant's inline forms (`;FOLD PTP P1 Vel=80 % PDAT1 ...;%{PE}`
with the PDAT/LDAT/FDAT data sets in the .dat).

The module protocol of seamgen.program.image:

    lower(ml, name, inline_forms=False) -> Doc     # the syntax tree of the program
    format(doc) -> {file name: text}
    render(ml, name, ...) == format(lower(ml, name, ...))
    parse(files) -> Doc                            # lark grammar GRAMMAR; ProgramError("..", "FILE:LINE")
    image(doc) -> ProgramImage                     # SI units, steps in execution order

The modules by job: tree (the syntax tree Doc and its text: format), lower (KrlBuilder:
motion list -> tree; render), parse (grammar and reader: text -> tree), image (tree ->
ProgramImage). The package's attributes lower, parse and image are the protocol functions,
not the modules of the same name: import from a module as
`from seamgen.program.krl.parse import GRAMMAR`."""

from seamgen.program.krl.image import image
from seamgen.program.krl.lower import GUN_OUTPUT, lower, render
from seamgen.program.krl.parse import GRAMMAR, parse
from seamgen.program.krl.tree import BASE_NO, TOOL_NO, Doc, format

__all__ = ["BASE_NO", "GRAMMAR", "GUN_OUTPUT", "TOOL_NO", "Doc", "format", "image", "lower", "parse", "render"]
