"""``python -m abff_vtk``: the ``abff-vtk`` command line (:func:`abff_vtk.cli.main`)."""

import sys

from .cli import main

sys.exit(main())
