"""``fpse-lab summary``: decays of one or many runs against the hot-end temperature, and the onset."""

from __future__ import annotations

import sys
from pathlib import Path

from .common import EXIT_FAILED, EXIT_OK, add_conversion_options, print_json


def add_parser(sub) -> None:
    p = sub.add_parser("summary", help="every decay against the hot-end temperature; the measured onset",
                       description="Identify run files and CSV exports (folders and glob patterns too) and "
                                   "tabulate every decay with the hot-end temperature during it, grouped by "
                                   "temperature step (a sweep's sweep_point events, or clusters of hot-end "
                                   "temperature), with the measured onset of self-oscillation (where the "
                                   "trend of zeta(T) reaches zero) beside the engine model's prediction.")
    p.add_argument("inputs", nargs="+", metavar="RUN_OR_CSV", help="run file, CSV export, folder or glob pattern")
    p.add_argument("--json", action="store_true", help="print the summary as JSON (rows, steps, onset, model_onset_c)")
    p.add_argument("--plot", type=Path, metavar="PATH", help="write the zeta(T), f_n(T) figure (.png, .pdf, .svg)")
    add_conversion_options(p)
    p.set_defaults(func=cmd_summary)


def cmd_summary(args) -> int:
    from ..app.figures import check_figure_path, save_figure
    from ..app.summary import summary

    if args.plot is not None:
        check_figure_path(args.plot)
    s = summary(*args.inputs, calibration=args.calibration, sensitivity_v_per_m=args.sensitivity)
    for line in s.data["errors"]:
        print(f"error: {line}", file=sys.stderr)
    if args.plot is not None:
        from ..plots.summary import summary_figure
        figure = save_figure(summary_figure(s), args.plot)
        print(f"figure: {figure}", file=sys.stderr if args.json else sys.stdout)
    if args.json:
        print_json(s.to_dict())
    else:
        print(s.text())
    return EXIT_FAILED if s.data["errors"] else EXIT_OK
