"""The regime atlas: the long-term response over a grid of (Omega, alpha) at one eta.

- `cells`: the grid (`Axis`), the initial states, and one row per cell and state from the
  exact reference or an engine run, classified by the Poincare map.
- `analysis`: verdicts against the paper's Fig. 4 regions and the exact partition
  (`reference.partition`), engine agreement, the summary.
- `sweep`: running the rows on Dask and storing them (resumable).
- `outputs`, `figures`: ``summary.json`` and the atlas pictures.
"""
