"""Reading a program back: the format (export.json, else the file suffixes), the program's
files, and the format's post-processor that turns them into a ProgramImage
(seamgen.program.image: steps in execution order, SI units, 4x4 poses)."""

from __future__ import annotations

from pathlib import Path

from seamgen import runfolder
from seamgen.errors import InputFileError, ProgramError, SeamgenError
from seamgen.program.image import ProgramImage

SUFFIXES = {"krl": (".src", ".dat"), "rapid": (".mod", ".modx"), "urscript": (".script",), "csv": (".csv",)}
# where a program states its tool / robot base (for the FILE:LINE of a frames violation)
FRAME_LINES = {"TOOL": {"krl": r"assumed\s+TOOL_DATA", "rapid": r"\btooldata\b", "urscript": r"\bset_tcp\s*\(",
                        "csv": r"^tool,"},
               "ROBROOT": {"krl": r"assumed\s+\$ROBROOT", "csv": r"^robroot,"}}


def _format_of_folder(folder: Path) -> str:
    export = runfolder.read_export(folder)
    if export is not None:
        fmt = export.get("format")
        if fmt in SUFFIXES:
            return fmt
        raise InputFileError(f"{runfolder.EXPORT} names an unknown format {fmt!r}", folder / runfolder.EXPORT)
    found = [f for f, suf in SUFFIXES.items() if any(p.suffix.lower() in suf for p in folder.iterdir() if p.is_file())]
    if len(found) == 1:
        return found[0]
    if not found:
        raise InputFileError("no robot program in this folder (.src/.dat, .mod, .script or .csv)", folder)
    raise InputFileError(f"the folder holds programs of several formats ({', '.join(found)}): name a file", folder)


def _format_of_file(path: Path) -> str:
    for fmt, suf in SUFFIXES.items():
        if path.suffix.lower() in suf:
            return fmt
    raise InputFileError(f"unknown program file type {path.suffix or '(none)'!r}: .src/.dat (KRL), .mod (RAPID), "
                         ".script (URScript) or .csv", path)


def program_files(path: str | Path) -> tuple[str, Path, dict[str, str]]:
    """(format, program folder, {file name: text}) of a program folder or a file in it. All
    files of the format in the folder are read (a KRL program is all its .src/.dat pairs)."""
    path = Path(path)
    if not path.exists():
        raise InputFileError("program not found", path)
    if path.is_dir():
        folder, fmt = path, _format_of_folder(path)
    else:
        folder, fmt = path.parent, _format_of_file(path)
    files = {}
    for p in sorted(folder.iterdir()):
        if p.is_file() and p.suffix.lower() in SUFFIXES[fmt]:
            try:
                files[p.name] = p.read_text(encoding="utf-8")
            except UnicodeDecodeError as e:
                raise InputFileError(f"not a text file (byte {e.start} is not UTF-8)", p) from None
            except OSError as e:
                raise InputFileError(f"cannot read ({e.strerror})", p) from None
    if not files:
        raise InputFileError(f"no {fmt} program files ({'/'.join(SUFFIXES[fmt])}) in the folder", folder)
    return fmt, folder, files


def parser_of(fmt: str):
    """The post-processor module of fmt if it can read programs back (parse and image)."""
    from seamgen.program import format_module

    try:
        module = format_module(fmt)
    except ImportError as e:
        raise ProgramError(f"the {fmt} post-processor cannot be loaded ({e})", f"--format {fmt}") from None
    if not (callable(getattr(module, "parse", None)) and callable(getattr(module, "image", None))):
        raise ProgramError(f"reading {fmt} programs back is not implemented yet (no parse/image)", fmt)
    return module


def load_program(path: str | Path) -> tuple[str, Path, dict[str, str], ProgramImage]:
    """(format, program folder, {file: text}, ProgramImage) of a program folder or a file in it."""
    fmt, folder, files = program_files(path)
    module = parser_of(fmt)
    try:
        image = module.image(module.parse(files))
    except SeamgenError:
        raise
    except (ValueError, KeyError, IndexError, TypeError) as e:
        raise ProgramError(f"cannot read the {fmt} program ({type(e).__name__}: {e})", folder) from None
    if not image.steps:
        raise ProgramError("the program has no motion statement", folder)
    return fmt, folder, files, image


def read_program(path: str | Path) -> tuple[str, dict[str, str], ProgramImage]:
    """(format, {file: text}, ProgramImage) of a program folder or a file in it."""
    fmt, _, files, image = load_program(path)
    return fmt, files, image


def frame_line(files: dict[str, str] | None, fmt: str, which: str) -> tuple[str, int] | None:
    """(file, line) of the first line stating the program's tool ('TOOL') or robot base
    ('ROBROOT'), or None."""
    import re

    pat = FRAME_LINES.get(which, {}).get(fmt)
    if not pat or not files:
        return None
    rx = re.compile(pat, re.I)
    for name in sorted(files):
        for n, line in enumerate(files[name].splitlines(), 1):
            if rx.search(line):
                return name, n
    return None
