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
        if args.fit:  # --fit: the engine model fitted to every decay (fl.fit_engine)
            from ..app.fit import fit_engine
            fitted = fit_engine(source, _DecaysOf(result), setup=args.setup)
            result["fit"] = fitted.to_dict()
        if args.plot is not None:
            from ..analysis.report import plot_report
            plot_report(result, source.channels, args.plot)
            if args.fit:
                from ..app.figures import save_figure
                from ..plots.fit import fit_figure
                fit_plot = save_figure(fit_figure(fitted), args.plot.with_name(f"{args.plot.stem}-fit{args.plot.suffix}"))
    if source.is_run and not args.no_store:
        from ..runs.reader import write_analysis
        write_analysis(args.input, result, __version__)
    if args.json:
        print_json(result)
    else:
        print(format_text(result))
        if args.fit:
            print(fitted.text())
            if args.plot is not None:
                print(f"fit plot: {fit_plot}")
    return 0


class _DecaysOf:
    """identify's result dict seen as the result object ``fl.fit_engine`` reads (channels[NAME].units,
    .decays[i].t_start_s, .t_end_s, .fn_hz, .zeta). Until fl.identify's result objects land, then
    remove: pass the result object itself."""

    def __init__(self, result: dict):
        from types import SimpleNamespace
        self.channels = {}
        for name, ch in (result.get("channels") or {}).items():
            decays = [SimpleNamespace(t_start_s=row["decay"].get("start_s", row["start_s"]), t_end_s=row["stop_s"],
                                      fn_hz=row["decay"].get("fn_hz"), zeta=row["decay"].get("zeta"),
                                      zeta_stderr=row["decay"].get("zeta_stderr"),
                                      fn_stderr_hz=row["decay"].get("fn_stderr_hz"))
                      for row in ch.get("segments", []) if row.get("regime") == "decay" and row.get("decay")]
            self.channels[name] = SimpleNamespace(units=ch.get("units", ""), decays=decays)
