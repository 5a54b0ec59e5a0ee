"""``fpse-lab identify``: damping ratio, frequencies and spectrum of every free decay.

Exit code: 0 when every channel of every file was identified; 1 when some were not (their
errors on stderr, the other results printed); 2 when the input is bad or nothing could be
identified (one ``error:`` line per problem, nothing on stdout).
"""

from __future__ import annotations

import sys
from pathlib import Path

from .common import EXIT_FAILED, EXIT_OK, EXIT_USAGE, add_conversion_options, print_json


def add_parser(sub) -> None:
    p = sub.add_parser("identify", help="damping ratio, frequencies and spectrum of every free decay",
                       description="Identify every free decay of run files (.h5) and oscilloscope / DAQ CSV "
                                   "exports: damping ratio, natural and damped frequency with standard errors, "
                                   "and the hot-end temperature during each decay. Folders and glob patterns "
                                   "give every run file and CSV export in them.")
    p.add_argument("inputs", nargs="+", metavar="INPUT", help="run file, CSV export, folder or glob pattern")
    p.add_argument("--json", action="store_true",
                   help="print the result as JSON (for several files a list, one entry per file with its 'source'; "
                        "a file that could not be read has an 'error')")
    p.add_argument("--plot", type=Path, metavar="PATH",
                   help="write the report figure (.png, .pdf, .svg); with several files, one per file "
                        "(PATH-<run name>.png)")
    p.add_argument("--fit", action="store_true", help="also fit the magnetic-spring engine model to each decay")
    p.add_argument("--setup", type=Path, help="setup for --fit (default: the setup stored in the run)")
    p.add_argument("--no-store", action="store_true", help="do not write the result into the run file's /analysis")
    add_conversion_options(p)
    p.set_defaults(func=cmd_identify)


def cmd_identify(args) -> int:
    from ..app.figures import check_figure_path
    from ..app.identify import identify
    from ..app.runs import expand_inputs
    from ..errors import UserError

    if args.plot is not None:
        check_figure_path(args.plot)
    files, problems = expand_inputs(args.inputs)
    several = len(args.inputs) > 1 or len(files) != 1 or Path(args.inputs[0]).is_dir()
    results, errors = [], list(problems)
    failed_files = [{"source": line.split(": ", 1)[0], "error": line} for line in problems]
    for path in files:
        try:
            result = identify(path, store=not args.no_store, calibration=args.calibration,
                              sensitivity_v_per_m=args.sensitivity, fit=args.fit, fit_setup=args.setup)
        except UserError as exc:
            errors.append(str(exc))
            failed_files.append({"source": str(path), "error": str(exc)})
            continue
        errors += [f"{result.source}: {result.channels[n].error}" for n in result.failed]
        if args.plot is not None and len(result.failed) < len(result.channels):
            figures = _save_figures(result, args.plot, several, args.calibration, args.sensitivity)
            for figure in figures:
                print(f"figure: {figure}", file=sys.stderr if args.json else sys.stdout)
        results.append(result)
    identified = [r for r in results if len(r.failed) < len(r.channels)]
    for line in errors:
        print(f"error: {line}", file=sys.stderr)
    if not identified:
        return EXIT_USAGE
    if args.json:  # several inputs: one entry per file, a file that could not be read with its "error"
        # each result's data as it is: print_json makes the strict-JSON copy (to_dict's) on the way out
        print_json([r.data for r in results] + failed_files if several else results[0].data)
    else:
        print("\n\n".join(r.text() for r in results))
    return EXIT_FAILED if errors else EXIT_OK


def _save_figures(result, path: Path, several: bool, calibration, sensitivity) -> list[Path]:
    """The report figure of ``result`` at ``path`` (PDF: a page per decay) and, with ``--fit``,
    the model fit over the data beside it as ``<name>-fit<suffix>``."""
    from ..app.figures import save_figure, save_pages
    from ..app.identify import report_figures

    if several:
        path = path.with_name(f"{path.stem}-{result.run_name}{path.suffix}")
    saved = [save_pages(report_figures(result, path.suffix.lower() == ".pdf", calibration, sensitivity), path)]
    if result.fit is not None:
        from ..plots.fit import fit_figure
        saved.append(save_figure(fit_figure(result.fit), path.with_name(f"{path.stem}-fit{path.suffix}")))
    return saved
