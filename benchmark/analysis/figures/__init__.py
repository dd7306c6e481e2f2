"""Figures 2-6 of the paper, regenerated from our runs, and the figures of the suite's own stages and studies:
a module per figure, over one shared style.

Every figure has a ``build_...(...) -> Figure`` that draws it from data and a ``figure...(..., out_dir)`` that
draws it and writes ``<name>.png`` and ``<name>.pdf`` into ``out_dir`` (`style.save_figure`). The modules:

- `style`: what every figure shares: sizes, fonts, the fixed colour of each grid entry and the reference
  policies' look, the "no runs" panel, and PNG and PDF bytes without timestamps;
- `across_seeds`: the rule of every bar and band across seeds, a Student-t interval (`across_seeds.mean_ci`;
  the statistics' bootstrap intervals are `benchmark.analysis.intervals`), and the check of the tidy frames the
  figures read;
- `embedding`: task codes as 2-D points, for Figs. 2 and 6;
- `fig2` ... `fig6`: the paper's figures, one module each; Fig. 4 is drawn from a plain description of the
  implementation (`benchmark.learning.framework.describe_method`), so that this package imports no torch;
- `aggregate`: the aggregate figure (IQM intervals and performance profiles);
- `inference`: where task inference breaks (decodability against usage);
- `budget`, `paper_pilot`: the figures of the budget study and of the data pilot at the paper's budget.

A figure's stage in dvc.yaml depends on its own module and on those it imports from here, so that a change to
one figure redraws that figure alone.
"""

FIGURE_NAMES = ("fig2", "fig3", "fig4", "fig5", "fig6", "aggregate")
