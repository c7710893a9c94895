"""Environment TOML → Scene: convex obstacles, contact surfaces, the IRIS domain, seeds and start.

All positions in the world frame (m), z up. Every obstacle is a bounded convex polytope, available
as H-rep `A x <= b` (unit normals) and V-rep `vertices`.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from .errors import SpecError
from .geometry import Polytope, frozen_array
from .spec import Fields, read_bytes, read_toml, shown
from .surfaces import surface_obstacle

OBSTACLE_KINDS = ("box", "polytope", "mesh")
#: Heights (m) above the start xy that must be free: the robot stands there.
START_CLEAR_HEIGHT = (0.0, 1.0)
#: Thinnest obstacle (m): its largest inscribed ball has at least half this diameter. A near-flat
#: polytope has unit normals fitted to rounding noise, and IRIS regions around it are meaningless.
MIN_OBSTACLE_THICKNESS = 2e-3
#: Smallest extent (m) of the IRIS domain on every axis.
MIN_DOMAIN_EXTENT = 0.1
#: Most obstacles, surfaces, seeds, and vertices of one polytope obstacle, in a file (each obstacle
#: and seed costs IRIS time in every frame's regions).
MAX_OBSTACLES, MAX_SURFACES, MAX_SEEDS, MAX_VERTICES = 200, 100, 50, 10_000
#: Obstacle names taken by the simulation's own geoms (planner_core.simulate.model.FLOOR: its floor plane).
RESERVED_OBSTACLE_NAMES = ("floor",)
#: Largest mesh file read (bytes).
MAX_MESH_BYTES = 64 << 20


@dataclass(frozen=True)
class Obstacle:
    """A named convex obstacle."""

    name: str
    kind: str
    polytope: Polytope

    @property
    def A(self) -> np.ndarray:
        return self.polytope.A

    @property
    def b(self) -> np.ndarray:
        return self.polytope.b

    @property
    def vertices(self) -> np.ndarray:
        return self.polytope.vertices

    def inflated(self, margin: float) -> "Obstacle":
        return replace(self, polytope=self.polytope.inflated(margin))


@dataclass(frozen=True, eq=False)
class Surface:
    """A planar contact patch through `point` with unit outward `normal`."""

    name: str
    point: np.ndarray
    normal: np.ndarray

    def distance(self, points) -> np.ndarray:
        """Signed distance (m) of points above the plane along its normal."""
        return (np.asarray(points, dtype=float) - self.point) @ self.normal


@dataclass(frozen=True, eq=False)
class Start:
    """Where the robot stands: base position on the ground (m) and heading about z (rad)."""

    xy: np.ndarray
    yaw: float


@dataclass(frozen=True, eq=False)
class EndBox:
    """An axis-aligned box (world m) where the robot's base and feet must end (planner_core.ends)."""

    lower: np.ndarray
    upper: np.ndarray

    def contains(self, point) -> bool:
        point = np.asarray(point, dtype=float)
        return bool(np.all(point >= self.lower) and np.all(point <= self.upper))


@dataclass(frozen=True, eq=False)
class Scene:
    name: str
    description: str
    path: Path | None
    domain: Polytope
    obstacles: tuple[Obstacle, ...]
    surfaces: tuple[Surface, ...]
    start: Start
    seeds: tuple[np.ndarray, ...]
    margin: float = 0.0
    end: EndBox | None = None
    _inflated: dict = field(default_factory=dict, init=False, repr=False)

    @property
    def domain_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper) corners of the IRIS domain box."""
        vertices = self.domain.vertices
        return vertices.min(axis=0), vertices.max(axis=0)

    def inflated(self, margin: float) -> "Scene":
        """The same scene with every obstacle grown by `margin` (m); used for per-frame clearance.
        Memoised per margin (planning asks for the same few clearances on every re-plan)."""
        if margin < 0:
            raise ValueError("margin must be non-negative")
        if margin == 0:
            return self
        if margin not in self._inflated:
            self._inflated[margin] = replace(
                self, obstacles=tuple(o.inflated(margin) for o in self.obstacles), margin=self.margin + margin
            )
        return self._inflated[margin]

    def obstacle_containing(self, point, tol: float = 0.0) -> Obstacle | None:
        """The first obstacle whose interior holds `point` (deeper than `tol`), else None."""
        point = np.asarray(point, dtype=float)
        for obstacle in self.obstacles:
            if np.all(obstacle.A @ point < obstacle.b - tol):
                return obstacle
        return None

    def surface(self, name: str) -> Surface:
        for surface in self.surfaces:
            if surface.name == name:
                return surface
        raise KeyError(name)


def environments_dir() -> Path:
    return Path(str(resources.files("environments")))


def resolve_environment(path_or_name: str | Path, relative_to: Path | None = None) -> Path:
    """A packaged environment name (`knee_knocker`) or a path (relative to `relative_to`)."""
    text = str(path_or_name)
    if not text.endswith(".toml") and "/" not in text:
        path = environments_dir() / f"{text}.toml"
        if len(text) > 100 or not path.is_file():
            known = sorted(p.stem for p in environments_dir().glob("*.toml"))
            raise SpecError(shown(text), "environment", f"no packaged environment of that name (known: {', '.join(known)})")
        return path
    path = Path(text)
    if not path.is_absolute() and relative_to is not None:
        path = relative_to / path
    return path


def load_scene(path_or_name: str | Path) -> Scene:
    """Read an environment TOML file (see docs/formats.md) into a validated Scene."""
    path = resolve_environment(path_or_name)
    return scene_from_table(read_toml(path), path)


def scene_from_table(table: dict, path: Path) -> Scene:
    """A validated Scene from the TOML table of an environment file; `path` names it in errors and
    anchors relative mesh paths."""
    path = Path(path)
    root = Fields(table, path)
    root.reject_unknown({"name", "description", "domain", "obstacles", "surfaces", "start", "seeds", "end"})
    domain = read_domain(root.table_of("domain"))
    obstacles = tuple(read_obstacle(fields, path.parent) for fields in root.tables("obstacles", MAX_OBSTACLES))
    surfaces = tuple(read_surface(fields) for fields in root.tables("surfaces", MAX_SURFACES))
    check_unique(path, "obstacles", [o.name for o in obstacles])
    for i, obstacle in enumerate(obstacles):
        if obstacle.name in RESERVED_OBSTACLE_NAMES:
            raise SpecError(path, f"obstacles[{i}].name", f"the obstacle name {obstacle.name!r} is reserved (the simulation's floor plane)")
    check_unique(path, "surfaces", [s.name for s in surfaces])
    scene = Scene(
        name=root.string("name", path.stem, max_length=100),
        description=root.string("description", ""),
        path=path,
        domain=domain,
        obstacles=obstacles,
        surfaces=surfaces,
        start=read_start(root.table_of("start", {})),
        seeds=tuple(read_seed(fields) for fields in root.tables("seeds", MAX_SEEDS)),
        end=read_end(root.table_of("end"), domain) if "end" in table else None,
    )
    check_start(scene, root)
    check_surfaces(scene, root)
    for i, seed in enumerate(scene.seeds):
        check_seed(scene, seed, where=path, field=f"seeds[{i}].point")
    return scene


def check_unique(path: Path, key: str, names: list[str]) -> None:
    """A SpecError naming the first repeated name of the tables `key`."""
    for i, name in enumerate(names):
        if name in names[:i]:
            raise SpecError(path, f"{key}[{i}].name", f"duplicate {key[:-1]} name {name!r} (also {key}[{names.index(name)}])")


def read_domain(fields: Fields) -> Polytope:
    fields.reject_unknown({"lower", "upper"})
    lower, upper = fields.vector("lower", 3), fields.vector("upper", 3)
    if np.any(upper - lower < MIN_DOMAIN_EXTENT):
        raise fields.error("upper", f"must exceed lower by at least {MIN_DOMAIN_EXTENT} m on every axis "
                                    f"(lower {lower.tolist()}, upper {upper.tolist()})")
    return Polytope.box(lower, upper)


def read_obstacle(fields: Fields, base: Path) -> Obstacle:
    name = fields.string("name", max_length=100)
    kind = fields.string("kind")
    if kind not in OBSTACLE_KINDS:
        raise fields.error("kind", f"unknown obstacle kind {kind!r} (expected one of: {', '.join(OBSTACLE_KINDS)})")
    ball = None
    if kind == "box":
        fields.reject_unknown({"name", "kind", "center", "size", "rpy"})
        vertices = box_vertices(fields)
        ball = (fields.vector("center", 3), float(np.min(fields.vector("size", 3))) / 2.0)   # exact for a box
    elif kind == "polytope":
        fields.reject_unknown({"name", "kind", "vertices"})
        vertices = fields.matrix("vertices", 3, MAX_VERTICES)
    else:
        fields.reject_unknown({"name", "kind", "path", "scale", "position", "rpy"})
        vertices = mesh_vertices(fields, base)
    field = "vertices" if kind == "polytope" else ("size" if kind == "box" else "path")
    try:
        polytope = Polytope.from_vertices(vertices)
    except ValueError as error:
        raise fields.error(field, f"obstacle {name!r}: {error}") from None
    if ball is not None:
        object.__setattr__(polytope, "chebyshev", ball)   # Polytope.chebyshev without its LP
    _, radius = polytope.chebyshev
    if not 2 * radius >= MIN_OBSTACLE_THICKNESS:
        raise fields.error(field, f"obstacle {name!r} is {1e3 * max(2 * radius, 0.0):.2g} mm thick, "
                                  f"thinner than {1e3 * MIN_OBSTACLE_THICKNESS:g} mm")
    return Obstacle(name=name, kind=kind, polytope=polytope)


def box_vertices(fields: Fields) -> np.ndarray:
    center = fields.vector("center", 3)
    size = fields.vector("size", 3)
    if np.any(size <= 0):
        raise fields.error("size", f"every extent must be positive, got {size.tolist()}")
    rotation = Rotation.from_euler("xyz", fields.vector("rpy", 3, [0.0, 0.0, 0.0])).as_matrix()
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float)
    return center + (corners * size / 2.0) @ rotation.T


def mesh_vertices(fields: Fields, base: Path) -> np.ndarray:
    import trimesh

    mesh_path = Path(fields.string("path"))
    if not mesh_path.is_absolute():
        mesh_path = base / mesh_path
    try:
        data = read_bytes(mesh_path, MAX_MESH_BYTES)
    except SpecError as error:
        raise fields.error("path", f"mesh {mesh_path}: {error.problem}") from None
    try:
        mesh = trimesh.load(trimesh.util.wrap_as_stream(data), file_type=mesh_path.suffix.lstrip(".").lower(), force="mesh")
        vertices = np.asarray(mesh.convex_hull.vertices, dtype=float)
    except Exception as error:  # trimesh raises many types for unreadable files
        raise fields.error("path", f"cannot read mesh {mesh_path}: {type(error).__name__}") from None
    scale_value = fields.raw("scale", 1.0)
    if isinstance(scale_value, list):
        scale = fields.vector("scale", 3)
    else:
        scale = np.full(3, fields.number("scale", 1.0, positive=True, within=(0.0, 1e3)))
    if np.any(scale <= 0):
        raise fields.error("scale", "must be positive")
    rotation = Rotation.from_euler("xyz", fields.vector("rpy", 3, [0.0, 0.0, 0.0])).as_matrix()
    return (vertices * scale) @ rotation.T + fields.vector("position", 3, [0.0, 0.0, 0.0])


def read_seed(fields: Fields) -> np.ndarray:
    fields.reject_unknown({"point"})
    return frozen_array(fields.vector("point", 3))


def read_surface(fields: Fields) -> Surface:
    fields.reject_unknown({"name", "point", "normal"})
    normal = fields.vector("normal", 3)
    norm = np.linalg.norm(normal)
    if norm < 1e-9:
        raise fields.error("normal", "must be a non-zero vector")
    return Surface(
        name=fields.string("name", max_length=100),
        point=frozen_array(fields.vector("point", 3)),
        normal=frozen_array(normal / norm),
    )


def read_end(fields: Fields, domain: Polytope) -> EndBox:
    """The `[end]` box: `lower` < `upper` on every axis, overlapping the domain."""
    fields.reject_unknown({"lower", "upper"})
    lower, upper = fields.vector("lower", 3), fields.vector("upper", 3)
    if np.any(upper <= lower):
        raise fields.error("upper", f"must exceed lower on every axis (lower {lower.tolist()}, upper {upper.tolist()})")
    d_lower, d_upper = domain.vertices.min(axis=0), domain.vertices.max(axis=0)
    if np.any(upper <= d_lower) or np.any(lower >= d_upper):
        raise fields.error("lower", f"the end box {lower.tolist()}..{upper.tolist()} lies outside the domain "
                                    f"{d_lower.tolist()}..{d_upper.tolist()}")
    return EndBox(frozen_array(lower), frozen_array(upper))


def read_start(fields: Fields) -> Start:
    fields.reject_unknown({"xy", "yaw"})
    return Start(xy=frozen_array(fields.vector("xy", 2, [0.0, 0.0])), yaw=fields.number("yaw", 0.0, within=(-10.0, 10.0)))


def check_start(scene: Scene, root: Fields) -> None:
    """The vertical segment above the start xy (START_CLEAR_HEIGHT) must miss every obstacle."""
    x, y = scene.start.xy
    for obstacle in scene.obstacles:
        low, high = START_CLEAR_HEIGHT
        A, b = obstacle.A, obstacle.b
        slack = b - A[:, 0] * x - A[:, 1] * y
        az = A[:, 2]
        for a, s in zip(az, slack):
            if abs(a) < 1e-12:
                if s <= 0:
                    break
            elif a > 0:
                high = min(high, s / a)
            else:
                low = max(low, s / a)
        else:
            if high - low > 1e-9:
                raise SpecError(
                    root.where, "start.xy",
                    f"the robot's start {scene.start.xy.tolist()} is inside obstacle {obstacle.name!r}",
                )


#: How far (m) an obstacle may reach behind a surface on none of its faces (an unbounded floor): mesh
#: obstacles resting on the ground have vertices a fraction of a millimetre below it.
FLOOR_TOLERANCE = 1e-3


def check_surfaces(scene: Scene, root: Fields) -> None:
    """Every surface lies on a face of an obstacle (surfaces.surface_obstacle) or is an unbounded floor
    that no obstacle reaches behind: a plane through an obstacle's edge or interior (a round rail's
    top line) would be taken for a floor under everything, and its obstacle for one not touched."""
    for i, surface in enumerate(scene.surfaces):
        if surface_obstacle(scene, surface) is not None:
            continue
        behind = [(float(np.max(surface.distance(o.vertices))), -float(np.min(surface.distance(o.vertices))), o.name)
                  for o in scene.obstacles]
        behind = [b for b in behind if b[1] > FLOOR_TOLERANCE]
        if behind:
            _, depth, name = max(behind)   # the obstacle nearest the plane: the one it was meant to lie on
            raise SpecError(
                root.where, f"surfaces[{i}].point",
                f"surface {surface.name!r} lies on no face of an obstacle (at least 3 vertices in its plane, "
                f"the obstacle behind it), so it is an unbounded floor, but obstacle {name!r} reaches "
                f"{depth:.4f} m behind it: put the surface on a face of the obstacle it belongs to",
            )


def check_seed(scene: Scene, seed: np.ndarray, where, field: str, what: str = "seed") -> None:
    """A seed (or target: `what`) must lie inside the domain and outside every obstacle of `scene`."""
    if not scene.domain.contains(seed):
        lower, upper = scene.domain_bounds
        raise SpecError(
            where, field, f"{what} {np.round(seed, 4).tolist()} is outside the domain {lower.tolist()}..{upper.tolist()}"
        )
    obstacle = scene.obstacle_containing(seed)
    if obstacle is not None:
        inflated = f" (inflated by {scene.margin:.3f} m)" if scene.margin > 0 else ""
        raise SpecError(where, field, f"{what} {np.round(seed, 4).tolist()} is inside obstacle {obstacle.name!r}{inflated}")
