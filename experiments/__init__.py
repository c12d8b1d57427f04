"""The experiments over avsignal, as a package: paper.py (make paper), report/ (REPORT.md
from the run directories), evaluate.py, learned.py, sweeps_report.py.

Run a script from the repository root as a module (``python -m experiments.paper ...``, what
the Makefile does) or as a file (``python experiments/paper.py ...``, from any directory:
a script run as a file puts the repository root on ``sys.path`` itself, before it imports a
sibling). Importing a module here changes nothing of ``sys.path``.
"""
