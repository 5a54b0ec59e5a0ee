"""Report figures: each function takes result objects and returns a matplotlib ``Figure``.

Nothing here saves a file: the caller (the application layer, or a user's script) decides
where a figure goes (``fpse_lab.app.figures.save_figure`` checks the format and folder). Every
figure carries the run name, the setup and the hot-end temperature; tests render each one
and check it has its parts (axes labels, panels, lines).

Figures are drawn with the Agg backend through ``matplotlib.figure.Figure`` (no pyplot, no
global state), so plotting works on a machine without a display and in threads.
"""

from .fit import fit_figure  # noqa: E402,F401  (fl.plots.fit_figure)
from .stability import stability_figure  # noqa: E402,F401  (fl.plots.stability_figure)
from .identify import identify_report  # noqa: E402,F401  (fl.plots.identify_report)
from .summary import summary_figure  # noqa: E402,F401  (fl.plots.summary_figure)
