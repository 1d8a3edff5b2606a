"""Contours of an image array with their hierarchy: extract_contours and its checks.

Topology from OpenCV (which boundaries exist, which are holes, what encloses
what), geometry from marching squares (:mod:`.marching`); outer boundaries by
decreasing area, each followed by its holes.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence

import cv2
import numpy as np
from numpy.typing import ArrayLike

from ..errors import ExtractionError, InputError
from ..io.arguments import _fmt
from .coordinates import _world_map
from .field import VolumeSide, _dark_objects, _prepare_field
from .marching import _marching_squares
from .outline import (
    MAX_MASK_SMOOTHING,
    _check_num_points,
    _check_spacing,
    _clean,
    _degenerate,
    _smooth_mask_outlines,
    resample_contour,
)
from .results import Contour, ExtractionResult, SkippedContour, _signed_area
from .simplify import DEFAULT_MIN_WIDTH, PictureField, check_min_width, simplify_field

__all__ = ["DEFAULT_MIN_AREA_PIXELS", "DEFAULT_MIN_AREA_FRACTION", "extract_contours"]

logger = logging.getLogger(__name__)


#: Default minimum area of a contour, in pixels (a 4 x 4 speck).
DEFAULT_MIN_AREA_PIXELS = 16.0

#: Default minimum area of a contour, as a fraction of the largest outer boundary's area.
DEFAULT_MIN_AREA_FRACTION = 1e-3


def _hierarchy_depths(parents: np.ndarray) -> np.ndarray:
    depth = -np.ones(parents.size, dtype=np.int64)
    for start in range(parents.size):
        chain = []
        node = start
        while node >= 0 and depth[node] < 0:
            chain.append(node)
            node = parents[node]
        base = -1 if node < 0 else depth[node]
        for offset, item in enumerate(reversed(chain), start=1):
            depth[item] = base + offset
    return depth


def _hole_background(contour: np.ndarray, inside: np.ndarray, back_labels: np.ndarray) -> int:
    """Label of the background component enclosed by an OpenCV hole contour.

    It is the label of a background 4-neighbour of the contour that lies inside
    the contour's polygon.  Suzuki's border following starts a hole border at
    a pixel whose right neighbour is in the hole, so that candidate is tried
    first; the others only if it fails.
    """
    x0, y0 = (int(v) for v in contour[0, 0])
    if not inside[y0, x0 + 1] and cv2.pointPolygonTest(contour, (x0 + 1.0, float(y0)), False) > 0:
        return int(back_labels[y0, x0 + 1])
    xy = contour.reshape(-1, 2)
    x = np.concatenate([xy[:, 0] + 1, xy[:, 0] - 1, xy[:, 0], xy[:, 0]])
    y = np.concatenate([xy[:, 1], xy[:, 1], xy[:, 1] + 1, xy[:, 1] - 1])
    background = ~inside[y, x]
    x, y = x[background], y[background]
    labels, first = np.unique(back_labels[y, x], return_index=True)
    for lab, i in zip(labels, first, strict=True):
        if cv2.pointPolygonTest(contour, (float(x[i]), float(y[i])), False) > 0:
            return int(lab)
    return -1


#: A contour that runs along at least this fraction of one image edge ...
EDGE_FRACTION = 0.5

#: ... as a strip (its area over its length along the edge squared is below this) is
#: taken for background (an uneven illumination, a table) when choosing the largest object ...
STRIP_RATIO = 0.2

#: ... if another object has at least this fraction of its area.
OTHER_AREA_FRACTION = 0.1


def _edge_strip(points: np.ndarray, area: float, shape: tuple[int, int]) -> bool:
    """Whether a pixel-frame outline is a strip along most of one image edge.

    On an edge the outline has a point per pixel (it closes along the edge), so
    the points on it count its length there.
    """
    rows, cols = shape
    x, y = points[:, 0], points[:, 1]
    for values, edge, length in ((x, -0.5, rows), (x, cols - 0.5, rows), (y, -0.5, cols),
                                 (y, rows - 0.5, cols)):  # fmt: skip
        along = np.count_nonzero(np.abs(values - edge) < 1e-6)
        if along >= EDGE_FRACTION * length and area < STRIP_RATIO * along**2:
            return True
    return False


def _validate_options(
    contours: str,
    min_area: float,
    num_points: int | None,
    spacing: float | None,
    mask_smoothing: int,
) -> None:
    if contours not in ("largest", "all"):
        raise InputError(f"contours must be 'largest' or 'all', got {contours!r}")
    if min_area is not None and (
        isinstance(min_area, bool)
        or not isinstance(min_area, (int, float, np.integer, np.floating))
        or not math.isfinite(min_area)
        or min_area < 0
    ):
        raise InputError(f"min_area must be a finite number >= 0, got {min_area!r}")
    if num_points is not None and spacing is not None:
        raise InputError("give either num_points or spacing, not both")
    if num_points is not None:
        _check_num_points(num_points)
    if spacing is not None:
        _check_spacing(spacing)
    if (
        isinstance(mask_smoothing, bool)
        or not isinstance(mask_smoothing, (int, float, np.integer, np.floating))
        or not math.isfinite(mask_smoothing)
        or int(mask_smoothing) != mask_smoothing
        or not 0 <= mask_smoothing <= MAX_MASK_SMOOTHING
    ):
        raise InputError(
            f"mask_smoothing must be an integer from 0 to {MAX_MASK_SMOOTHING} (passes), "
            f"got {mask_smoothing!r}"
        )


def extract_contours(
    image: ArrayLike,
    *,
    level: float | None = None,
    channel: int | str | None = None,
    label: int | None = None,
    invert: bool | None = None,
    contours: str = "largest",
    min_area: float | None = None,
    holes: bool = True,
    num_points: int | None = None,
    spacing: float | None = None,
    pixel_spacing: float | Sequence[float] | None = None,
    origin: Sequence[float] | None = None,
    mask_smoothing: int = 20,
    min_width: float = DEFAULT_MIN_WIDTH,
    source: str | None = None,
    side: VolumeSide | None = None,
) -> ExtractionResult:
    """Extract closed sub-pixel contours from an image array.

    Parameters
    ----------
    image : array_like
        ``(rows, columns)`` or ``(rows, columns, channels)`` (OpenCV order:
        blue, green, red, alpha), any real dtype or bool.
    level : float, optional
        Threshold in image units: the foreground is ``image > level``.  By
        default half-way between the smallest and the largest value for a
        binary mask and for a mask drawn anti-aliased (at least 90 % of the
        pixels at those two values: the half-coverage boundary), Otsu's
        threshold for other grey images.
    channel : int or str, optional
        For colour images: ``"gray"`` (the default: BT.601 luma of blue, green
        and red; alpha is ignored), ``"blue"``, ``"green"``, ``"red"``,
        ``"alpha"`` (or ``b``, ``g``, ``r``, ``a``), or an index into the
        channel axis.
    label : int, optional
        For label images: the boundary of the pixels equal to ``label``.
    invert : bool, optional
        ``True``: the foreground is below the level (dark objects on a light
        background); ``False``: above it.  By default (``None``) the side is
        chosen from the picture: above, unless most of the image border lies
        above the level (the border is taken to be background).  The side
        taken is in :attr:`ExtractionResult.foreground`.  Label images ignore
        ``None`` (the label is the foreground).
    contours : {"largest", "all"}
        ``"largest"``: the outer boundary with the largest area, with its
        holes; ``"all"``: every outer boundary (islands inside holes included).
    min_area : float, optional
        Contours enclosing less than this area (in the output units, pixel**2
        or world**2) are left out, an outer boundary together with its holes.
        By default the larger of :data:`DEFAULT_MIN_AREA_PIXELS` pixels and
        :data:`DEFAULT_MIN_AREA_FRACTION` of the largest outer boundary's area:
        specks and holes of pixel noise are dropped, the largest object never
        is.  Pass ``0`` to keep every contour.
    holes : bool
        Keep the boundaries of holes.
    num_points, spacing : optional
        Resample every contour to this many points, or to points this far
        apart (output units), uniformly in arc length.
    pixel_spacing : float or (float, float), optional
        ``(sx, sy)``; with ``origin``, switches the output to world
        coordinates (see the module notes).
    origin : (float, float), optional
        World position of the centre of pixel ``[0, 0]``.
    mask_smoothing : int
        Taubin smoothing passes for the staircase outline of binary masks
        (0 keeps the raw marching-squares outline).  Grey images are never
        smoothed.
    min_width : float
        Parts of the objects and gaps between them at most this many pixels
        wide are removed before tracing (a grey opening and closing, see
        :mod:`abff_vtk.extraction.simplify`): by default one-pixel necks,
        spurs and cracks, which no implicit curve coarser than a pixel can
        follow without additional branches.  ``0`` traces the field as it is.
    source : str, optional
        Name of the picture, for messages.
    side : VolumeSide, optional
        For a slice of a volume: the level and the foreground side decided
        once for the whole volume (:func:`~abff_vtk.extraction.field.volume_side`),
        used instead of ``level`` and ``invert`` so that every slice takes the
        same side (ignored with ``label``).
        :func:`~abff_vtk.extraction.extract_slice_contours` passes it.

    Returns
    -------
    ExtractionResult
        A sequence of :class:`Contour`, with the contours that had to be skipped
        (for example fewer than 3 points after resampling) in ``skipped``.

    Raises
    ------
    ExtractionError
        No usable contour: constant or all-background image, a level outside
        the image's values, a missing label, everything below ``min_area``.
    InputError
        Invalid options or image array.

    Examples
    --------
    A disc of radius 6 centred at (10, 9), as a smooth grey field (its signed
    distance), and its boundary at level 0:

    >>> import numpy as np
    >>> from abff_vtk.extraction import extract_contours
    >>> y, x = np.mgrid[0:20, 0:20]
    >>> disc = 6.0 - np.hypot(x - 10, y - 9)
    >>> (contour,) = extract_contours(disc, level=0.0)
    >>> radius = np.hypot(*(contour.points - [10, 9]).T)
    >>> bool(np.all(np.abs(radius - 6) < 0.02))
    True
    >>> world = extract_contours(disc, level=0.0, pixel_spacing=0.5, origin=(100, 0))
    >>> world[0].coordinates, round(world[0].area / contour.area, 6)
    ('world', 0.25)
    """
    name = "the image" if source is None else source
    _validate_options(contours, min_area, num_points, spacing, mask_smoothing)
    min_width = check_min_width(min_width)
    world = pixel_spacing is not None or origin is not None
    try:
        array = np.asarray(image)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} is not an array: {exc}") from None
    if array.ndim not in (2, 3) or (array.ndim == 3 and not 1 <= array.shape[2] <= 4):
        raise InputError(
            f"{name} must be (rows, columns) or (rows, columns, 1..4 channels), "
            f"got shape {array.shape}"
        )
    if array.shape[0] < 1 or array.shape[1] < 1:
        raise InputError(f"{name} is empty (shape {array.shape})")
    scale, offset = _world_map(pixel_spacing, origin, array.shape[:2], name)
    prepared = _prepare_field(
        array, level=level, channel=channel, label=label, invert=invert, source=name, side=side
    )
    level_value = prepared.level
    values = simplify_field(prepared.values, level_value, min_width)
    field = PictureField(
        values, level_value, prepared.binary, min_width, int(mask_smoothing), scale, offset
    )
    values = np.where(values == level_value, np.nextafter(level_value, -np.inf), values)
    padded = np.pad(values, 1, mode="edge")
    ring = np.ones(padded.shape, dtype=bool)
    ring[1:-1, 1:-1] = False
    padded[ring] = np.minimum(padded[ring], 2.0 * level_value - padded[ring])
    inside = padded > level_value

    binary = inside.astype(np.uint8)
    found, hierarchy = cv2.findContours(binary, cv2.RETR_TREE, cv2.CHAIN_APPROX_NONE)
    if not found:
        if min_width >= 1.0 and np.any(prepared.values > level_value):
            raise ExtractionError(
                f"every object in {name} is at most {_fmt(min_width)} px wide, and parts that "
                "thin are removed before tracing: lower --min-width (0 keeps them), or "
                "--tolerance-px, which sets it to twice its value"
            )
        raise ExtractionError(f"no contour found in {name}: check --level and --channel")
    parents = hierarchy[0][:, 3].astype(np.int64)
    depth = _hierarchy_depths(parents)
    _, fore_labels = cv2.connectedComponents(binary, connectivity=8, ltype=cv2.CV_32S)
    loops = _marching_squares(padded, level_value, inside)
    loop_fore = fore_labels.ravel()[loops.fore]

    # Outer boundary of a foreground component = its loop of largest |area|.
    by_component: dict[int, list[int]] = {}
    for i, comp in enumerate(loop_fore.tolist()):
        by_component.setdefault(comp, []).append(i)
    outer_loop: dict[int, int] = {}
    for comp, members in by_component.items():
        outer_loop[comp] = max(members, key=lambda i: abs(loops.area[i]))
    area_factor = scale[0] * scale[1]

    def component_of(k: int) -> int:
        x0, y0 = found[k][0, 0]
        return int(fore_labels[y0, x0])

    outers = [k for k in range(len(found)) if depth[k] % 2 == 0]
    outer_area = {k: abs(loops.area[outer_loop[component_of(k)]]) * area_factor for k in outers}
    if min_area is None:
        largest = max(outer_area.values(), default=0.0)
        min_area = max(DEFAULT_MIN_AREA_PIXELS * area_factor, DEFAULT_MIN_AREA_FRACTION * largest)
    kept_outers = [k for k in outers if outer_area[k] >= min_area]
    dropped = len(outers) - len(kept_outers)
    if not kept_outers:
        largest = max(outer_area.values())
        unit = "world units**2" if world else "pixels**2"
        raise ExtractionError(
            f"all {len(outers)} contour(s) of {name} enclose less than the minimum area "
            f"{_fmt(min_area)} {unit} (largest {_fmt(largest)}): lower --min-area"
        )
    kept_outers.sort(key=lambda k: -outer_area[k])
    notes: list[str] = []
    if contours == "largest":
        edge = [
            _edge_strip(loops.loop(outer_loop[component_of(k)]) - 1.0,
                        abs(loops.area[outer_loop[component_of(k)]]), array.shape[:2])
            for k in kept_outers
        ]  # fmt: skip
        others = [k for k, e in zip(kept_outers, edge, strict=True) if not e]
        first = kept_outers[0]
        if edge[0] and others and outer_area[others[0]] >= OTHER_AREA_FRACTION * outer_area[first]:
            notes.append(
                f"the largest contour of {name} is a strip along most of an image edge "
                "(uneven background, most likely): the largest of the others was taken; "
                "--all-contours keeps both"
            )
            kept_outers = others
        kept_outers = kept_outers[:1]

    children: dict[int, list[int]] = {}
    loop_back = np.zeros(0, dtype=np.int64)
    back_labels = np.zeros((0, 0), dtype=np.int32)
    if holes:
        for k in range(len(found)):
            if depth[k] % 2 == 1:
                children.setdefault(int(parents[k]), []).append(k)
        if any(k in children for k in kept_outers):
            _, back_labels = cv2.connectedComponents(1 - binary, connectivity=4, ltype=cv2.CV_32S)
            loop_back = back_labels.ravel()[loops.back]

    # Choose (OpenCV index, loop index, area), outer boundaries each followed by its holes.
    chosen: list[tuple[int, int, float]] = []
    skipped: list[SkippedContour] = []
    for k in kept_outers:
        comp = component_of(k)
        chosen.append((k, outer_loop[comp], outer_area[k]))
        members = [i for i in by_component[comp] if i != outer_loop[comp]]
        hole_loop = {int(loop_back[i]): i for i in members} if k in children else {}
        hole_items = []
        for h in children.get(k, []):
            back = _hole_background(found[h], inside, back_labels)
            if back not in hole_loop:
                reason = f"no sub-pixel outline matched a hole in {name} (internal error)"
                logger.warning("skipped: %s", reason)
                skipped.append(SkippedContour(True, math.nan, reason))
                continue
            area = abs(loops.area[hole_loop[back]]) * area_factor
            if area >= min_area:
                hole_items.append((h, hole_loop[back], area))
            else:
                dropped += 1
        hole_items.sort(key=lambda item: -item[2])
        chosen.extend(hole_items)

    coordinates = "world" if world else "pixel"
    skipped_count = len(skipped)

    def skip(hole: bool, area: float, reason: str) -> None:
        logger.debug("skipped: %s", reason)
        skipped.append(SkippedContour(hole, float(area), reason))

    # Degenerate outlines (fewer than 3 distinct points, or no area: a speck or a
    # one-pixel hole whose crossings all fall on one pixel centre, when its value
    # is within rounding of the level) are skipped, never returned.
    usable: list[tuple[int, float, np.ndarray]] = []
    for k, i, area in chosen:
        points = _clean(loops.loop(i) - 1.0)
        problem = _degenerate(float(loops.area[i]), float(loops.perimeter[i]))
        if not problem and points.shape[0] < 3:
            problem = f"{points.shape[0]} distinct point(s)"
        hole = bool(depth[k] % 2)
        if problem:
            what = "hole" if hole else "contour"
            skip(
                hole,
                area,
                f"{what} of area {_fmt(area)} in {name} is degenerate ({problem}, as its "
                "pixels are at the level): raise --min-area to drop such contours, or change "
                "--level",
            )
            continue
        usable.append((k, area, points))
    outlines = [points for _, _, points in usable]
    if prepared.binary:
        outlines = _smooth_mask_outlines(outlines, int(mask_smoothing))
    resampled = num_points is not None or spacing is not None
    result: list[Contour] = []
    final_index: dict[int, int] = {}
    for (k, area, _), points in zip(usable, outlines, strict=True):
        if world:
            points = np.asarray(offset) + np.asarray(scale) * points
        signed = _signed_area(points)
        outline_area = abs(signed)
        hole = bool(depth[k] % 2)
        what = "hole" if hole else "contour"
        if resampled:
            points = _clean(resample_contour(points, num_points=num_points, spacing=spacing))
        if points.shape[0] < 3:
            if spacing is not None:
                hint = (
                    f"spacing {_fmt(spacing)} is too coarse for it: use a smaller --spacing "
                    "or raise --min-area to drop it"
                )
            else:
                hint = "raise --min-area to drop it"
            skip(
                hole,
                area,
                f"{what} of area {_fmt(area)} in {name} has {points.shape[0]} point(s) "
                f"after filtering, fewer than 3: {hint}",
            )
            continue
        if resampled:
            signed = _signed_area(points)
        # Resampling to few points, or smoothing a tiny mask outline, can leave no
        # area or turn the outline the other way: such a contour is not returned.
        if not (math.isfinite(signed) and abs(signed) > 1e-9 * outline_area and outline_area > 0):
            problem = "no area left"
        elif (signed < 0) != hole:
            problem = "it turns the other way: too few points for its shape"
        else:
            problem = ""
        if problem:
            skip(
                hole,
                area,
                f"{what} of area {_fmt(area)} in {name} is degenerate after "
                f"{'resampling' if resampled else 'smoothing'} ({problem}): raise --min-area "
                "to drop it, or "
                + ("resample to more points" if resampled else "lower --mask-smoothing"),
            )
            continue
        parent = None
        ancestor = int(parents[k])
        while ancestor >= 0:
            if ancestor in final_index:
                parent = final_index[ancestor]
                break
            ancestor = int(parents[ancestor])
        final_index[k] = len(result)
        result.append(
            Contour(
                points,
                is_hole=hole,
                parent=parent,
                area=outline_area,
                level=prepared.reported_level,
                coordinates=coordinates,
            )
        )
    fresh = skipped[skipped_count:]
    if fresh:
        logger.warning(
            "skipped %d contour(s) of %s; the first: %s", len(fresh), name, fresh[0].reason
        )
    if not result:
        first = skipped[0].reason if skipped else "no contour"
        more = f" (and {len(skipped) - 1} more)" if len(skipped) > 1 else ""
        raise ExtractionError(
            f"no usable contour in {name}: {len(skipped)} found, none usable; the first: "
            f"{first}{more}. Try another --level (or none, for Otsu's threshold), --invert or "
            "--no-invert to choose the foreground side, or a smaller --min-area or --spacing"
        )
    if not prepared.from_border and _dark_objects(values, level_value):  # border foreground
        notes.append(
            f"most of the border of {name} is foreground ({prepared.foreground} the level): "
            "the largest contour may be the frame of the picture around its objects; "
            + ("--invert" if prepared.foreground == "above" else "--no-invert")
            + " takes the other side, or leave both out to decide from the border"
        )
    for note in notes:
        logger.info("%s", note)
    return ExtractionResult(
        contours=tuple(result),
        notes=tuple(notes),
        skipped=tuple(skipped),
        min_area=float(min_area),
        dropped=dropped,
        level=prepared.reported_level,
        coordinates=coordinates,
        pixel_spacing=scale,
        origin=offset,
        image_shape=(int(array.shape[0]), int(array.shape[1])),
        binary=prepared.binary,
        anti_aliased=prepared.anti_aliased,
        source=name,
        foreground=prepared.foreground,
        foreground_from_border=prepared.from_border,
        border_of="volume" if side is not None and label is None else "image",
        min_width=min_width,
        field=field,
    )
