"""``python -m abff_vtk.cli``: the ``abff-vtk`` command line."""

import sys

from . import main

sys.exit(main())
