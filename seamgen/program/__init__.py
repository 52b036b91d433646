"""Robot programs from a checked run: the controller-neutral motion list (motionlist), point
reduction (reduce), the shared formatting core (fmt), configuration labels (config), the
post-processors (krl, rapid, urscript, csvout: each render / parse / format / image, see
image.py) and what a program means once read back (image)."""

from seamgen.program.motionlist import MotionList, build_motion_list, kuka_status_turn

__all__ = ["MotionList", "build_motion_list", "kuka_status_turn", "export_program", "FORMATS"]

# format -> module in seamgen.program; the module's render(ml, name=..., traj=..., **options)
MODULES = {"krl": "krl", "rapid": "rapid", "urscript": "urscript", "csv": "csvout"}
FORMATS = tuple(MODULES)


def format_module(fmt: str):
    """The post-processor module of a format name."""
    import importlib

    from seamgen.errors import SeamgenError

    if fmt not in MODULES:
        raise SeamgenError(f"unknown format {fmt!r}; one of: {', '.join(FORMATS)}", "--format")
    return importlib.import_module(f"seamgen.program.{MODULES[fmt]}")


def export_program(run, fmt: str, out=None, tol_pos_mm: float | None = None, tol_ang_deg: float | None = None,
                   name: str | None = None, **options):
    """Write the program of a checked run in `fmt` into `out` (default RUN/programs/<fmt>),
    atomically as a folder. Returns (out, files, stats); stats['check_failed_gates'] names
    the gates the run failed in `seamgen check` (the program is written all the same).
    options go to the format's render (e.g. KRL inline_forms=True)."""
    from pathlib import Path

    from seamgen import runfolder
    from seamgen.program import motionlist as m

    module = format_module(fmt)
    run = runfolder.resolve_run(run)
    ml, traj, wc = build_motion_list(run, m.TOL_POS_MM if tol_pos_mm is None else tol_pos_mm,
                                     m.TOL_ANG_DEG if tol_ang_deg is None else tol_ang_deg)
    files = module.render(ml, name=name or "SEAMGEN", traj=traj, **options)
    out = Path(out) if out is not None else runfolder.program_folder(run, fmt)
    stats = {"format": fmt, "run": str(run), **ml.stats(), "files": sorted(files),
             "check_failed_gates": runfolder.failed_gates(run)}
    runfolder.write_program(out, files, stats)
    return out, sorted(files), stats
