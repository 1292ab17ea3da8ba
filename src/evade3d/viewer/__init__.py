"""Interactive replay of a run directory: one self-contained HTML page with a time slider.

``read_run`` (``viewer.run``) reads what ``evade3d run`` wrote; ``write_view``
(``viewer.page``, the only module that imports plotly) builds the page. Importing this
package imports neither plotly nor the figures, so the CLI can register ``evade3d view``
without the ``viz`` extra installed.
"""
