"""Named slots and bundles of the compiled kernels' arguments and results.

``stats`` (``int64``, one per round) counts what a round did, slot by slot.
"""

from __future__ import annotations

#: Slots of ``stats``: steps attempted, accepted, discarded, modified (a
#: coefficient set to zero), points skipped, and the changes tried against
#: ``max_attempts`` (sweep rounds; a point round tries one change per attempt).
ATTEMPTED, ACCEPTED, DISCARDED, MODIFIED, SKIPPED, TRIED = range(6)
