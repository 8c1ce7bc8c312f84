"""Records that plugins hand to the registry."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

__all__ = ["ImagePrior", "MapPlugin", "OptimiserPlugin", "SampleFrame"]


@dataclass(frozen=True)
class SampleFrame:
    """A built-in frame with its truth, for demos: image, camera, true pose, compass prior."""

    image: np.ndarray
    camera: Any
    x: float
    y: float
    heading_deg: float
    prior_heading_deg: float
    options: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class ImagePrior:
    """What a photo's own metadata says about where it was taken (``--prior-from-exif``).

    Attributes
    ----------
    camera : Camera
        The camera with the recorded attitude and height.
    heading_deg : float
        The heading prior, degrees CCW from the map's +x.
    options : dict
        Plugin options of the prior (e.g. the aerial prior window).
    notes : list of str
        What was assumed where the photo records nothing.
    """

    camera: Any
    heading_deg: float
    options: dict[str, Any] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)


@dataclass(frozen=True)
class MapPlugin:
    """A kind of map mapmatch can locate a camera on.

    Attributes
    ----------
    name : str
        What ``--plugin`` and ``Locator(name, ...)`` call it.
    summary : str
        One line for ``mapmatch plugins``.
    matcher : callable
        ``matcher(camera, *, preset, make_optimiser, **options) -> Matcher``;
        ``make_optimiser(**kwargs)`` builds the optimiser the user chose.
    default_camera : callable or None
        ``() -> Camera`` used when no camera is given.
    render : callable or None
        ``render(camera, *, x, y, heading_deg, rng, **options) -> ndarray`` (BGR image).
    sample : callable or None
        ``sample(*, rng, **options) -> SampleFrame``: the demo frame of ``mapmatch locate``
        with no ``--image``.
    presets : tuple of str
        Preset names accepted by ``matcher``; the first is the default.
    options : dict of str to str
        Extra keyword options ``matcher`` accepts, with a one-line description each.
    bench : callable or None
        ``bench(argv: list[str]) -> int``: runs ``mapmatch bench --plugin NAME ARGV...``
        (the plugin parses its own arguments) and returns the exit status.
    map_cache : bool
        The ``matcher`` factory takes a ``cache`` keyword (a
        :class:`~mapmatch.cache.MapCache`, or None) for its map grids.
    render_lonlat : bool
        ``render`` also takes ``lat=, lon=`` (degrees, WGS 84) instead of ``x, y``
        (``mapmatch render --lat --lon``).
    tracker : dict of str to object
        The plugin's calibrated :class:`~mapmatch.tracking.TrackerConfig` values, by flat
        name (e.g. its covariance scales); the rest keep the core defaults.
    required : tuple of str
        Options a user's own image needs (the aerial plugin's ``map``): their defaults
        serve only the built-in sample, so the CLI refuses a user's image without them.
    image_prior : callable or None
        ``image_prior(path, *, camera, options) -> ImagePrior``: the priors a photo records
        about itself (``mapmatch locate --prior-from-exif``); None: the plugin reads none.
    """

    name: str
    summary: str
    matcher: Callable[..., Any]
    default_camera: Callable[[], Any] | None = None
    render: Callable[..., np.ndarray] | None = None
    sample: Callable[..., SampleFrame] | None = None
    presets: tuple[str, ...] = ("default",)
    options: dict[str, str] = field(default_factory=dict)
    bench: Callable[[list[str]], int] | None = None
    map_cache: bool = False
    render_lonlat: bool = False
    tracker: dict[str, Any] = field(default_factory=dict)
    required: tuple[str, ...] = ()
    image_prior: Callable[..., ImagePrior] | None = None

    def check_options(self, options: dict[str, Any]) -> None:
        """Refuse option names the plugin does not declare.

        Raises
        ------
        PluginError
            Naming the unknown options and the valid ones.
        """
        from ..errors import PluginError

        unknown = sorted(set(options) - set(self.options))
        if unknown:
            valid = ", ".join(self.options) or "none"
            raise PluginError(f"plugin '{self.name}' has no option(s) {', '.join(unknown)}; valid: {valid}")


@dataclass(frozen=True)
class OptimiserPlugin:
    """An optimiser: ``factory(**options) -> Optimiser``."""

    name: str
    summary: str
    factory: Callable[..., Any]
