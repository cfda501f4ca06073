"""The look of each estimator, shared by every matplotlib figure and every Rerun recording, so
that one estimator looks the same everywhere: its colour everywhere, and in figures its line
style and marker too (Rerun draws no dashes or markers on a line: there colour tells them apart).

Every built-in estimator (and "truth") has a fixed colour in COLOURS; a variant (the
first-estimates "ekf-fej", a plug-in's robust "<base>-huber") is a darker shade of its base's
colour. Any other name (a plug-in) gets a colour from FALLBACK picked by a stable hash of the name (a plug-in's own "-huber" variant a
darker shade of that). `colour_for` gives RGB 0-255 (what Rerun takes), `mpl_colour` the same
colour as 0-1 floats (what matplotlib takes). The map's other layers have one colour each too
(WALLS, LANDMARKS; as floats through `floats`).

Estimators' values often coincide (the three Kalman filters agree to a millimetre, a robust
variant often follows its base), and a line drawn over another of the same shape hides it. So
in figures no two built-ins share both line style and marker (`line_style`, `marker`: a robust
variant is dashed with its base's marker, the Kalman filters have a dash pattern each), and
`layer_widths` draws lines in order from widest to narrowest, so an earlier line shows around
a later one that covers it.

The lowest floor of the package: imports nothing from bench.
"""

from __future__ import annotations

import zlib

RGB = tuple[int, int, int]

VARIANT_SUFFIXES = ("-huber", "-fej")  # a name ending in one of these is a variant of the rest
VARIANT_SHADE = 0.6  # a variant's colour is its base's scaled by this (darker)

_BASES: dict[str, RGB] = {
    "truth": (40, 40, 40),
    "ekf": (228, 26, 28),
    "ckf": (55, 126, 184),
    "srckf": (77, 175, 74),
    "isam2": (255, 127, 0),
    "batch": (152, 78, 163),
    "fixed-lag": (166, 86, 40),
}
WALLS: RGB = (90, 90, 90)
LANDMARKS: RGB = (120, 120, 120)  # the true landmarks (grey: no estimator's colour)
FALLBACK: tuple[RGB, ...] = (
    (247, 129, 191), (0, 139, 139), (153, 153, 0), (102, 102, 255), (204, 0, 102), (0, 0, 128),
)
# The line style and marker of each base (a robust variant: dashed, its base's marker); "" no marker.
LINE_STYLES: dict[str, str] = {"truth": "-", "ekf": "-", "ckf": "-.", "srckf": ":", "isam2": "-", "batch": "-",
                               "fixed-lag": "-"}
MARKERS: dict[str, str] = {"truth": "", "ekf": "o", "ckf": "s", "srckf": "^", "isam2": "D", "batch": "v",
                           "fixed-lag": "p"}
FALLBACK_MARKERS: tuple[str, ...] = ("P", "X", "*", "h", "<", ">")


def base_of(name: str) -> str:
    """The estimator a variant is a variant of ("ekf-fej" -> "ekf", "my-plugin-huber" ->
    "my-plugin", a configuration "isam2[relinearize_skip=1]" -> "isam2"), else name."""
    if name.endswith("]") and "[" in name:
        return name[: name.index("[")]
    for suffix in VARIANT_SUFFIXES:
        if name.endswith(suffix) and len(name) > len(suffix):
            return name[: -len(suffix)]
    return name


def shade(colour: RGB, factor: float = VARIANT_SHADE) -> RGB:
    """colour scaled towards black by factor (< 1 darker)."""
    r, g, b = (int(round(c * factor)) for c in colour)
    return r, g, b


COLOURS: dict[str, RGB] = {
    **_BASES,
    "ekf-fej": shade(_BASES["ekf"]),
}


def colour_for(name: str) -> RGB:
    """The fixed display colour of an estimator (or "truth") as RGB 0-255."""
    if name in COLOURS:
        return COLOURS[name]
    base = base_of(name)
    if base != name:
        return shade(colour_for(base))
    return FALLBACK[_hashed(name, len(FALLBACK))]


def _hashed(name: str, n: int) -> int:
    """A stable index in range(n) for a name with no fixed entry (a plug-in)."""
    return zlib.crc32(name.encode()) % n


def floats(colour: RGB) -> tuple[float, float, float]:
    """An RGB 0-255 colour as matplotlib's 0-1 floats."""
    r, g, b = colour
    return r / 255.0, g / 255.0, b / 255.0


def mpl_colour(name: str) -> tuple[float, float, float]:
    """colour_for(name) as matplotlib's 0-1 floats."""
    return floats(colour_for(name))


def line_style(name: str) -> str:
    """The matplotlib line style of an estimator: dashed for a robust variant, else its base's
    (solid for a plug-in)."""
    return "--" if base_of(name) != name else LINE_STYLES.get(name, "-")


def marker(name: str) -> str:
    """The matplotlib marker of an estimator ("" none, the truth's): a variant has its base's, a
    plug-in one of FALLBACK_MARKERS by the hash that picks its colour."""
    base = base_of(name)
    return MARKERS[base] if base in MARKERS else FALLBACK_MARKERS[_hashed(base, len(FALLBACK_MARKERS))]


def layer_widths(count: int, widest: float = 3.2, narrowest: float = 1.0) -> list[float]:
    """Line widths for `count` lines drawn in this order, from widest to narrowest, so that
    where lines coincide each earlier one shows as a border around the later ones."""
    step = (widest - narrowest) / max(count - 1, 1)
    return [widest - i * step for i in range(count)]
