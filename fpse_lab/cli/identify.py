"""``fpse-lab identify``: damping ratio, frequencies and spectrum of every free decay."""

from __future__ import annotations

from pathlib import Path

from .common import print_json


def add_parser(sub) -> None:
    p = sub.add_parser("identify", help="damping ratio, frequencies and spectrum of every free decay")
    p.add_argument("input", type=Path, help="run file (.h5) or CSV export")
    p.add_argument("--json", action="store_true", help="print the result as JSON on stdout")
    p.add_argument("--plot", type=Path, help="write a report figure (PNG, PDF, SVG)")
    p.add_argument("--fit", action="store_true", help="also fit the magnetic-spring engine model to each decay")
    p.add_argument("--setup", type=Path, help="setup for --fit (default: the setup stored in the run)")
    p.add_argument("--no-store", action="store_true", help="do not write the result into the run file's /analysis")
    p.set_defaults(func=cmd_identify)


def cmd_identify(args) -> int:
    from .. import __version__
    from ..analysis.identify import format_text, identify
    from ..runs.source import open_source

    with open_source(args.input) as source:
        result = identify(source.channels, source.events, source=str(args.input))
        if args.fit:
            from ..analysis.fit import fit_run
            result["fit"] = fit_run(source, result, setup_path=args.setup)
        if args.plot is not None:
            from ..analysis.report import plot_report
            plot_report(result, source.channels, args.plot)
    if source.is_run and not args.no_store:
        from ..runs.reader import write_analysis
        write_analysis(args.input, result, __version__)
    if args.json:
        print_json(result)
    else:
        print(format_text(result))
        if "fit" in result:
            from ..analysis.fit import format_text as format_fit
            print(format_fit(result["fit"]))
    return 0
