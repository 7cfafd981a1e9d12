"""Command-line tools: bringup, processes, graph, paper, sweep, plot, figures, bag_cli and the
executables table (``executables.py``, read by ``setup.py`` without importing the package)."""
