"""Batch fitting: many pictures in, one curve JSON per contour and a results table out.

The modules, in the order a batch goes through them: :mod:`.plan` (inputs to
work units, slices, output names), :mod:`.options` (limits, checks of the fit
and extraction options), :mod:`.outputs` (what is written in OUTDIR: curves,
extras, tables, resume state, the lock), :mod:`.engines` (process pool, serial,
Dask), :mod:`.worker` (one unit's reading, extraction and fits), :mod:`.run`
(:func:`run_batch` and the parent's loop; its notes describe the work model),
:mod:`.results` (rows, summary, errors) and :mod:`.cli` (``abff-vtk batch``).
"""

from .cli import add_batch_arguments, batch_options, main_batch
from .engines import DEFAULT_DASK_TIMEOUT
from .options import DEFAULT_MAX_PIXELS, DEFAULT_MAX_POINTS
from .outputs import LOCK_NAME
from .plan import BatchPlan, SliceSelection, WorkItem, WorkUnit, plan_batch, sanitize_name
from .results import COLUMNS, BatchOptionError, BatchStopped, BatchSummary, ItemResult
from .run import MAX_CHUNK, run_batch

__all__ = [
    "COLUMNS",
    "DEFAULT_MAX_POINTS",
    "DEFAULT_MAX_PIXELS",
    "MAX_CHUNK",
    "SliceSelection",
    "WorkItem",
    "WorkUnit",
    "BatchPlan",
    "ItemResult",
    "BatchSummary",
    "BatchOptionError",
    "BatchStopped",
    "DEFAULT_DASK_TIMEOUT",
    "LOCK_NAME",
    "sanitize_name",
    "plan_batch",
    "run_batch",
    "add_batch_arguments",
    "batch_options",
    "main_batch",
]
