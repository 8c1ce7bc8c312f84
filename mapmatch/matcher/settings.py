"""How the matcher searches: every option with its type, unit, range and meaning.

The defaults are the paper's method; a plugin's preset turns on the refinements.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from ..geometry import Camera
from ..params import param, validate

__all__ = ["MatchSettings", "with_told_sigmas"]

_INF = float("inf")


@dataclass(frozen=True)
class MatchSettings:
    """How the matcher searches (the defaults are the paper's method).

    Every field is declared with its type, unit and range (:func:`mapmatch.params.param`);
    a value outside them raises :class:`~mapmatch.errors.MapmatchError` naming the field.
    ``mapmatch.params.describe(MatchSettings)`` lists them.

    The second look (``retry_*``): a global search whose confidence is below
    ``retry_below`` gets a second look — the frame rectified with ``retry_attitude_deg``
    added to its levelled attitude, searched by a small swarm (``retry_swarm``; a
    :class:`~mapmatch.search.ParticleSwarm` matcher optimiser is resized, any other runs as
    it is) and polished (``retry_hypotheses`` separated peaks besides its best); the
    better polished pose wins. The levelling needs lines at right angles; a view of one
    near line and far, unsquared lines leaves an unannounced tilt that stretches the top
    view. With ``retry_attitude_lattice_deg`` a frame gets its second looks at a lattice of
    attitudes around camera.json's (or around an attitude reading) instead (a nearly level
    camera, whose far lines a degree of tilt or roll moves by tens of centimetres), also
    when its search is sure but fits worse than ``retry_score_below``.

    The polish ranks its poses, and the confidence is computed, by their score less
    ``attitude_weight · ½ Σ (correction / σ)²`` (:class:`~mapmatch.fitness.AttitudePrior`,
    ``σ`` = ``attitude_sigma``): maxima a posteriori of the camera's wobble, where a view of
    two far lines leaves the attitude free to slide. Reported scores stay eq. (11) with
    the negative evidence.
    """

    mode: str = param("nearest", str, choices=("nearest", "linear"),
                      doc="fitness of the global search: the paper's cell-rounded p, or sub-cell w")
    radius_m: float = param(4.5, float, "m", low=0, low_open=True,
                            doc="feature points farther than this from the camera are ignored (paper: 4.5 m)")
    max_points: int | None = param(None, int, low=1, nullable=True,
                                   doc="evenly subsample the top view to at most this many points (None: all)")
    pixel_stride: int = param(1, int, low=1,
                              doc="keep the feature pixels on every k-th image diagonal ((u + v) mod k = 0) "
                                  "before the inverse perspective map (1: all, the paper)")
    max_cells: int | None = param(None, int, low=1, nullable=True,
                                  doc="the global search reads at most this many cells of p (None: all, the paper)")
    heading_sweep_deg: float = param(0.0, float, "deg", low=0, high=180,
                                     doc="when no line gives the heading, search headings within ± this of the "
                                         "prior (0: trust the prior, as the paper does)")
    heading_step_deg: float = param(2.0, float, "deg", low=0.01, high=90,
                                    doc="spacing of the swept headings")
    attitude_tolerance_m: float | None = param(None, float, "m", low=0, low_open=True, nullable=True,
                                               doc="weight the global search's points by 1 / (1 + (s / tol)²), s the "
                                                   "ground shift per degree of tilt (None: equal, the paper)")
    hypotheses: int = param(1, int, low=1, high=64, doc="separated peaks of the global search polished")
    small_view_m: float | None = param(None, float, "m", low=0, low_open=True, nullable=True,
                                       doc="a global search that may get a second look (not a tracker's) of a "
                                           "view whose feature points span less than this (view_extent_m) "
                                           "polishes small_view_hypotheses peaks instead (None: never)")
    small_view_hypotheses: int = param(1, int, low=1, high=64,
                                       doc="separated peaks polished for a view under small_view_m: a metre of "
                                           "carpet fits many places of the coarse search almost equally")
    small_view_swarm: tuple[int, int] | None = param(
        None, tuple, length=2, item=int, low=1, nullable=True,
        doc="(particles, iterations) of the swarm that searches a view under small_view_m (None: the "
            "optimiser's own): the place of a few short lines is a narrow peak among many almost as high, "
            "and a view of few points is cheap to score")
    refine: bool = param(False, bool, doc="polish each hypothesis over (x, y, heading, Δtilt, Δroll, height scale)")
    refine_heading_deg: float = param(4.0, float, "deg", low=0, high=180, doc="heading range of the polish (±)")
    refine_prior_heading_deg: float | None = param(
        None, float, "deg", low=0, low_open=True, high=180, nullable=True,
        doc="in a look that gets no second look (a tracker's, a boxed search), a hypothesis whose heading (the view's "
            "line heading) lies farther than this from the compass prior is also polished from the prior's "
            "heading, and the better polish in another heading basin stands: a line heading a few degrees off (a "
            "bent or foreshortened line) leaves the polish in a local optimum (None: its own heading only)")
    refine_tilt_deg: float = param(3.0, float, "deg", low=0, high=30, doc="tilt range of the polish (±)")
    refine_roll_deg: float = param(3.0, float, "deg", low=0, high=30, doc="roll range of the polish (±)")
    refine_scale: float = param(0.06, float, low=0, high=0.9, doc="height-scale range of the polish (±)")
    refine_rounds: int = param(14, int, low=1, high=1000, doc="rounds of the polish (pattern search or least squares)")
    refine_points: int = param(400, int, low=1, doc="pixels used by the polish (evenly subsampled)")
    refine_position_m: float = param(0.6, float, "m", low=0, doc="position range of the polish (±)")
    refine_swarm: tuple[int, int] | None = param(None, tuple, length=2, item=int, low=1, nullable=True,
                                                 doc="(particles, iterations) of a local swarm before the polish")
    separation_m: float = param(1.0, float, "m", low=0, low_open=True,
                                doc="the reported second-best hypothesis is at least this far from the best")
    hypothesis_separation_m: float | None = param(None, float, "m", low=0, low_open=True, nullable=True,
                                                  doc="polished hypotheses are at least this far apart "
                                                      "(None: separation_m)")
    coverage_weight: float = param(0.0, float, low=0, high=10,
                                   doc="λ of the negative evidence: λ × the share of expected map features the "
                                       "frame lacks is subtracted (0: off, the paper)")
    coverage_range_m: float = param(3.5, float, "m", low=0, low_open=True, doc="reach of the footprint samples")
    coverage_spacing_m: float = param(0.1, float, "m", low=0.001, doc="lattice spacing of the footprint samples")
    coarse_max_d: float | None = param(None, float, "cells", low=0, low_open=True, nullable=True,
                                       doc="offer optimisers a smoother objective (eq. 8 with this max_d) for "
                                           "graduated optimisation (None: none)")
    refine_cell_m: float | None = param(None, float, "m", low=1e-4, nullable=True,
                                        doc="cell of the map the polish reads, when the map source can rasterise "
                                            "at another resolution (None: the search grid's)")
    refine_tolerance_m: float | None = param(None, float, "m", low=0, low_open=True, nullable=True,
                                             doc="like attitude_tolerance_m, for the polish's points")
    refine_method: str = param("pattern", str, choices=("pattern", "least_squares"),
                               doc="the polish's last stage: a pattern search on eq. (11), or robust "
                                   "Gauss–Newton on the points' distances to the lines")
    refine_scales_m: tuple[float, ...] = param((0.04,), tuple, "m", low=0, low_open=True,
                                               doc="scales of the least-squares polish's robust loss, widest first")
    prior_weight: float = param(0.05, float, low=0,
                                doc="a 1-σ offset from a call's position_prior costs half this (eq. 11 units)")
    refine_neighbour_m: float | None = param(
        None, float, "m", low=0, low_open=True, high=10, nullable=True,
        doc="a global search with a compass (one that may get second looks; a view of small_view_m or more) "
            "also polishes four starts this far ahead of, behind, left and right of the best polished pose of "
            "all its looks: the swarm settles on one of two junctions of the same shape 0.5-1 m apart (a "
            "penalty area's corner beside the goal area's on one goal line) and misses the other's narrow "
            "peak; a pose so found is no surer than the search's own answer, whose rivals do not back it "
            "(None: none)")
    refine_neighbour_below: float = param(1.0, float, low=-1, high=1,
                                          doc="with refine_neighbour_m, only a best polished pose scoring under "
                                              "this (eq. 11) gets the four starts: one that explains nearly all "
                                              "of its view has no better neighbour")
    refine_neighbour_gain: float = param(0.01, float, low=0, high=1,
                                         doc="with refine_neighbour_m, a start's polish is kept only when it scores "
                                             "this much more than the best (eq. 11) and ranks above it: the polish "
                                             "of a start 0.9 m along a line often ends on the line a few "
                                             "decimetres from the best, fitting as well")
    refine_drop: float = param(_INF, float, low=0, finite=False,
                               doc="least squares: hypotheses scoring more than this below the best after a "
                                   "loss scale are not polished further (inf: all are)")
    retry_below: float | None = param(None, float, low=0, high=1, nullable=True,
                                      doc="a global search less confident than this gets a second look "
                                          "(None: never, the paper)")
    retry_attitude_deg: tuple[float, float] = param((1.5, 0.0), tuple, "deg", length=2, low=-30, high=30,
                                                    doc="(Δtilt, Δroll) of the second look, added to the levelled "
                                                        "attitude")
    retry_score_below: float | None = param(
        None, float, low=0, high=1, nullable=True,
        doc="a global search whose best polished score (eq. 11 with the negative evidence) is below this also "
            "gets the second look, however sure its hypotheses are of each other: a view whose camera is a degree "
            "off what camera.json says fits no place well (None: retry_below alone)")
    retry_attitude_lattice_deg: float | None = param(
        None, float, "deg", low=0, low_open=True, high=10, nullable=True,
        doc="the second looks are taken at the attitudes (Δtilt, Δroll) of a lattice of this spacing around "
            "camera.json's (retry_attitude_rings rings, but for the first look's own; with an attitude reading, "
            "one ring around the reading at most 2 σ apart) instead of at retry_attitude_deg alone: a nearly level "
            "camera's unannounced tilt and roll move its far lines by tens of centimetres, and a look started a "
            "degree closer to the camera's attitude polishes to it; the best polished pose of all looks stands "
            "(None: retry_attitude_deg)")
    retry_attitude_rings: int = param(1, int, low=1, high=3,
                                      doc="rings of that lattice (1: its 3 × 3 attitudes, 2: 5 × 5): a ring is "
                                          "looked at only while the looks so far found no polished pose scoring "
                                          "retry_score_below or more")
    retry_swarm: tuple[int, int] = param((25, 12), tuple, length=2, item=int, low=1,
                                         doc="(particles, iterations) of the second look's swarm")
    retry_hypotheses: int = param(0, int, low=0, high=64,
                                  doc="separated peaks of the second look polished besides its best")
    attitude_sigma: tuple[float, float, float] = param((1.5, 1.5, 0.03), tuple, length=3, low=0, low_open=True,
                                                       doc="1-σ priors of the polish's Δtilt (°), Δroll (°) and "
                                                           "height scale")
    attitude_weight: float = param(0.0, float, low=0,
                                   doc="weight of the attitude prior that ranks polished poses (0: eq. 11 alone)")
    camera_check_sigma: tuple[float, float, float] | None = param(
        None, tuple, length=3, low=0, low_open=True, nullable=True,
        doc="1-σ priors (Δtilt °, Δroll °, height scale) of the camera check: a confident answer is polished "
            "again with them (ranges ±2σ, the height's ±4σ/3) and loses its confidence when that fits "
            "camera_check_gain better (None: no check)")
    camera_check_gain: float = param(0.02, float, low=0, low_open=True, high=1,
                                     doc="score gain (eq. 11 units) of the camera check's polish that says the "
                                         "camera is not what camera.json says")
    camera_check_shift_m: float | None = param(
        None, float, "m", low=0, low_open=True, nullable=True,
        doc="the camera check also fails an answer that its polish moves farther than this while fitting at least "
            "as well (a gain of 0 or more) to a camera more than camera_check_shift_sigmas of attitude_sigma from "
            "camera.json's in tilt, roll or height: the pose holds only for the camera as told, and the view "
            "prefers one its σ does not allow (None: the gain alone decides)")
    camera_check_shift_sigmas: float = param(2.0, float, low=0,
                                             doc="with camera_check_shift_m: how many σ of attitude_sigma the "
                                                 "check's camera must lie from camera.json's")
    camera_check_cap: float = param(0.5, float, low=0, high=1,
                                    doc="the confidence of an answer that fails the camera check is at most this")

    def __post_init__(self) -> None:
        validate(self)


# a σ of 0 in camera.json means exact: the polish's prior then pins the value this closely;
# beyond the second bound a prior is flat for every pose the polish can reach (and its
# square stays finite)
_EXACT = (0.05, 0.05, 0.001)
_FLAT = (90.0, 90.0, 1.0)


def with_told_sigmas(settings: MatchSettings, camera: Camera) -> MatchSettings:
    """``settings`` whose polish priors are the camera's stated uncertainty.

    A ``camera.json`` that states ``tilt_sigma_deg``, ``roll_sigma_deg`` or
    ``height_sigma_m`` replaces that component of ``attitude_sigma`` (the height as a
    scale, ``height_sigma_m / height_m``; 0 pins it; at most 90° and a scale of 1, where a
    prior is flat), and the polish's ranges grow to at least 3 σ of what is told (at most
    ±30°, a scale of ±0.9) so that the polish can reach a camera that far off.

    Parameters
    ----------
    settings : MatchSettings
    camera : Camera

    Returns
    -------
    MatchSettings
        ``settings`` itself when the camera states no σ.
    """
    told = (camera.tilt_sigma_deg, camera.roll_sigma_deg,
            None if camera.height_sigma_m is None else camera.height_sigma_m / camera.height_m)
    if all(t is None for t in told):
        return settings
    sig = tuple(d if t is None else min(max(float(t), e), f)
                for t, d, e, f in zip(told, settings.attitude_sigma, _EXACT, _FLAT))
    reach = [3.0 * g if t is not None else 0.0 for t, g in zip(told, sig)]  # only what is told widens
    return replace(settings, attitude_sigma=sig,
                   refine_tilt_deg=max(settings.refine_tilt_deg, min(30.0, reach[0])),
                   refine_roll_deg=max(settings.refine_roll_deg, min(30.0, reach[1])),
                   refine_scale=max(settings.refine_scale, min(0.9, reach[2])))
