"""ABB RAPID post-processor (IRC5 / OmniCore): one module NAME.mod with the tool (PERS
tooldata), the work object of the body (PERS wobjdata), the targets (CONST robtarget /
jointtarget), speeds and zones, PROC main() and one PROC per seam pass. MoveAbsJ to axis
targets (home, via points), MoveJ to the Cartesian pre-point of each pass, MoveL while
sealing, the gun switched time-accurately by TriggIO + TriggL. What is written and read,
and what is assumed: docs/formats/rapid.md.

The module protocol (see seamgen.program.image): lower(ml, name) -> Doc, format(doc) ->
{file: text}, render = format . lower, parse(files) -> Doc (a lark grammar of exactly the
emitted subset, comments kept, ProgramError "FILE:LINE" otherwise), image(doc) ->
ProgramImage.

Gun timing (GunEvent: switch `delay_ms` after the start of move `move`):
  delay >= 0: `TriggIO T,0\\Start\\DOp:=doGun,1\\DODelay:=d;` before the TriggL of that
    move (distance 0 from its start point, then d seconds later);
  delay < 0:  `TriggIO T,t\\Time\\DOp:=doGun,1;` before the TriggL (TriggJ for the
    pre-point) of the move before it (t seconds before that move's end point).
image() maps both back to GunSwitch(step, delay_s); \\Start with a distance D > 0 is read
as D / (programmed speed) seconds after the start.

The modules by job: tree (the syntax tree Doc and its text: format), lower (motion list ->
tree; render), parse (grammar: text -> tree), image (RapidReader: tree -> ProgramImage).
The package's attributes lower, parse and image are the protocol functions, not the
modules of the same name: import from a module as
`from seamgen.program.rapid.parse import GRAMMAR`."""

from seamgen.program.rapid.image import RapidReader, image
from seamgen.program.rapid.lower import GUN_SIGNAL, lower, render
from seamgen.program.rapid.parse import GRAMMAR, parse
from seamgen.program.rapid.tree import INDENT, Doc, format

__all__ = ["GRAMMAR", "GUN_SIGNAL", "INDENT", "Doc", "RapidReader", "format", "image", "lower", "parse", "render"]
