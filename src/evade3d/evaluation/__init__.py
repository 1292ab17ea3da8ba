"""Evaluation at scale: randomized encounters (``encounters``), statistics (``stats``),
the sweep over methods × classes × seeds (``sweep``), its figures (``plots``, the only
module here that imports matplotlib) and the ``evade3d sweep`` command (``command``)."""
