"""``Locator``: the library entry point for navigation stacks."""

from __future__ import annotations

from typing import Any

import numpy as np

from .geometry import Camera, CameraLike, load_camera
from .errors import MapmatchError, PluginError
from .grid import MapGrid
from .cache import MapCache
from .contracts import MatcherProtocol
from .matcher import Trace
from .plugins import MapPlugin, PluginRegistry, make_registry
from .result import LocateResult
from .params import checked_rng
from .sensors import attitude_reading
from .tracking.config import TrackerConfig

__all__ = ["Locator"]


class Locator:
    """Locate a camera on a map plugin's map, reusing everything that can be precomputed.

    Parameters
    ----------
    plugin : str
        Map plugin name (``"soccer_field"``, ``"aerial"``, ...).
    camera : Camera, mapping, path or None, keyword-only
        ``camera.json`` as a mapping or path; ``None`` takes the plugin's default camera.
    optimiser : str, keyword-only
        ``"pso"`` (default), ``"exhaustive"`` or any registered optimiser.
    preset : str or None, keyword-only
        A preset of the plugin (soccer_field: ``"default"`` or ``"paper"``); None takes the
        plugin's first.
    registry : PluginRegistry, optional, keyword-only
        Where to find plugins (default: a fresh one from the installed entry points).
    cache : bool or MapCache, keyword-only
        Read and store the prepared map on disk (:mod:`mapmatch.cache`): a second
        ``Locator`` on the same map reads it back instead of building it. False: build.
    **options
        Plugin options (soccer_field: ``field="spl"|"kidsize"``; aerial: ``map=...``).

    Examples
    --------
    >>> loc = Locator("soccer_field", camera="camera.json")          # doctest: +SKIP
    >>> r = loc.locate(image, heading_deg=40.0, rng=0)               # doctest: +SKIP
    >>> r.x, r.y, r.heading_deg, r.score, r.evaluations              # doctest: +SKIP
    """

    def __init__(
        self,
        plugin: str,
        *,
        camera: CameraLike | None = None,
        optimiser: str = "pso",
        preset: str | None = None,
        registry: PluginRegistry | None = None,
        cache: bool | MapCache = True,
        **options: Any,
    ) -> None:
        self.registry = registry if registry is not None else make_registry()
        self.plugin: MapPlugin = self.registry.map(plugin)
        self.camera = self._camera(camera)
        self.preset = preset if preset is not None else self.plugin.presets[0]
        if self.preset not in self.plugin.presets:
            raise PluginError(
                f"unknown preset '{self.preset}' for plugin '{plugin}'; valid: {', '.join(self.plugin.presets)}"
            )
        self.registry.optimiser(optimiser)  # fail early, naming the valid ones
        self.optimiser_name = optimiser
        self.plugin.check_options(options)

        def make_optimiser(**kw: Any) -> Any:
            return self.registry.optimiser(optimiser, **kw)

        if self.plugin.map_cache:
            options["cache"] = cache if isinstance(cache, MapCache) else MapCache(enabled=bool(cache))
        self.matcher: MatcherProtocol = self.plugin.matcher(
            self.camera, preset=self.preset, optimiser=optimiser, make_optimiser=make_optimiser, **options
        )

    def _camera(self, camera: CameraLike | None) -> Camera:
        if camera is not None:
            return load_camera(camera)
        if self.plugin.default_camera is None:
            raise PluginError(f"plugin '{self.plugin.name}' needs a camera")
        return self.plugin.default_camera()

    @property
    def grid(self) -> MapGrid:
        """The map grid (built once)."""
        return self.matcher.grid

    def tracker_config(self, **options: Any) -> TrackerConfig:
        """The tracker options for this plugin: its calibrated values, then ``options`` (flat names).

        Raises
        ------
        MapmatchError
            On an unknown option or a value outside its declaration.
        """
        return TrackerConfig().with_values(**{**self.plugin.tracker, **options})

    def locate(self, image: np.ndarray, *, heading_deg: float, rng: Any = None,
               attitude_deg: tuple[float, float] | None = None, attitude_sigma_deg: float = 0.5) -> LocateResult:
        """Locate the camera in one image.

        Parameters
        ----------
        image : ndarray, shape (height, width, 3)
            BGR uint8 camera image of the camera's size (not modified).
        heading_deg : float, keyword-only
            Compass prior, degrees counter-clockwise from the map's +x.
        rng : int, Generator or None, keyword-only
            Seed of the optimiser; the same seed gives the same answer.
        attitude_deg : (tilt_deg, roll_deg) or None, keyword-only
            The camera's tilt and roll this frame as an attitude sensor measures them (an
            IMU with the head's joint angles), in ``camera.json``'s convention. None: the
            matcher estimates them from the frame's lines.
        attitude_sigma_deg : float, keyword-only
            1-σ error of ``attitude_deg``, degrees.

        Returns
        -------
        LocateResult
            ``x, y`` (metres), ``heading_deg``, ``score`` (eq. 11), ``evaluations``, timings.

        Raises
        ------
        MapmatchError
            On bad input (its subclasses name the problem), or an ``attitude_deg`` for a
            plugin whose matcher takes no attitude reading.
        """
        checked_rng(rng)
        reading = attitude_reading(attitude_deg, attitude_sigma_deg)
        if reading is None:
            return self.matcher.locate(image, heading_deg=heading_deg, rng=rng)
        if not self.matcher.capabilities.attitude_reading:
            raise MapmatchError(f"plugin '{self.plugin.name}' takes no attitude_deg (its matcher has no attitude prior)")
        return self.matcher.locate(image, heading_deg=heading_deg, rng=rng, attitude_reading=reading)

    def geojson(self, result: LocateResult) -> dict[str, Any]:
        """An RFC 7946 GeoJSON Feature of a result (longitude, latitude).

        The matcher's own when its capabilities declare one (the aerial plugin's: the camera's
        position, its image footprint and its 1-σ ellipse); else a Point at the result's
        ``lat``/``lon`` with the result's values as properties.

        Raises
        ------
        MapmatchError
            When the result has no latitude/longitude (a map without a geographic frame).
        """
        if self.matcher.capabilities.geojson:
            return self.matcher.geojson(result)  # type: ignore[attr-defined]
        d = result.to_dict()
        if "lat" not in d or "lon" not in d:
            raise PluginError(f"GeoJSON needs a map with latitude/longitude; plugin '{self.plugin.name}' gives none")
        props = {k: v for k, v in d.items() if k not in ("lat", "lon")}
        return {"type": "Feature", "geometry": {"type": "Point", "coordinates": [d["lon"], d["lat"]]},
                "properties": props}

    def trace(self, image: np.ndarray, *, heading_deg: float, rng: Any = None,
              record: bool = True, **search: Any) -> tuple[LocateResult, Trace]:
        """Like :meth:`locate`, also returning each stage's output (features, top view, swarm).

        ``search`` passes ``box``, ``optimiser`` and ``seeds`` to :meth:`Matcher.run`.
        """
        return self.matcher.run(image, heading_deg=heading_deg, rng=checked_rng(rng), record=record, **search)
