"""The zero set of an implicit B-spline: its branches, certified from the coefficients.

On each knot cell ``f`` is one polynomial, a convex combination of the
``K x K`` coefficients acting there, so a cell whose coefficients all share a
strict sign holds no zero.  The remaining cells are split into ``2^L x 2^L``
sub-cells, and ``f`` on each sub-cell is written in Bernstein form (its control
net), which bounds it more tightly.  A sub-cell is

* *empty* when its control net has one strict sign;
* *a graph over x* when the net of ``df/dy`` has one strict sign (then each
  vertical line meets the zero set at most once, so the zero set inside is a
  set of disjoint arcs, each a graph, and no closed component fits inside);
  likewise *a graph over y*;
* *unresolved* otherwise; then the level ``L`` is raised, up to a floor.

The crossings of the zero set with sub-cell edges are the exact roots of
univariate polynomials; in a graph cell, sorting its crossings along the graph
axis and pairing them in turn gives its arcs.  Joining arcs through shared
crossings gives the connected components.  The count is *certified* when no
unresolved sub-cell is left (up to floating-point rounding of the roots); it
is *sampled* otherwise.

The work is done by compiled (numba) kernels, one knot cell at a time.  Their
arithmetic is fixed operation by operation (nets and power forms as chains of
fused multiply-adds in the order of numpy's ``einsum`` / BLAS, each root by its
own 60-step bisection), so the result does not depend on how the work is
batched.  Work whose outcome is certain is skipped: an edge polynomial whose
Bernstein coefficients and end signs agree, clear of rounding, has no
crossing, and a knot cell whose net has one strict sign, clear of rounding,
with no crossing on its edges, is empty at every level.

The package's modules, each used only by those after it:

* :mod:`.bernstein`: exact Bernstein subdivision maps and the Bernstein-to-power
  matrix;
* :mod:`.fused`: the fused multiply-add the nets are accumulated with;
* :mod:`.crossings`: edge polynomials, root brackets, the batched bisection and
  the crossing points (knot edges and inner sub-cell edges);
* :mod:`.cells`: knot-cell and sub-cell nets, the clear-of-zero test of a knot
  cell, sub-cell kinds and the refinement from level to level;
* :mod:`.chains`: arcs paired per sub-cell, components walked along their
  chains;
* :mod:`.merging`: touching pieces merged;
* :mod:`.tracing`: the compiled trace, all of the above in one call;
* :mod:`.result`: the :class:`ZeroSet` result;
* :mod:`.compute`: :func:`zero_set`, driving the compiled kernels.
"""

from .bernstein import bernstein_maps as bernstein_maps
from .compute import zero_set
from .merging import MERGE_TOLERANCE as MERGE_TOLERANCE
from .refine import refine_polyline
from .result import ZeroSet

__all__ = ["ZeroSet", "zero_set", "refine_polyline"]
