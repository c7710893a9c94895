"""One colour per planned frame, shared by every view (RGB 0–255)."""

FRAME_COLORS = {
    "T": (231, 76, 60),
    "LF": (52, 152, 219),
    "RF": (26, 188, 156),
    "LK": (155, 89, 182),
    "RK": (241, 196, 15),
    "LH": (230, 126, 34),
    "RH": (46, 204, 113),
}
OBSTACLE_COLOR = (140, 140, 150)
SURFACE_COLOR = (90, 160, 90)
REGION_COLOR = (90, 200, 255)
ERROR_COLOR = (220, 30, 30)

FRAME_DESCRIPTIONS = {"T": "torso", "LF": "left foot", "RF": "right foot", "LK": "left knee", "RK": "right knee",
                      "LH": "left hand", "RH": "right hand"}


def frame_legend() -> str:
    """One coloured square and name per frame (markdown; ■ is in every text font)."""
    return " ".join(f"<span style='color:rgb{FRAME_COLORS[f]}'>■</span> {f} {FRAME_DESCRIPTIONS[f]}" for f in FRAME_COLORS)
