"""Procedural street world along a road path, built in chunks on demand.

Lateral offsets are metres right of the camera track (negative = left).  The
camera drives in the right lane of a two-lane road (KITTI was recorded in
Germany, right-hand traffic): the road spans ``ROAD`` laterally, the oncoming
lane is centred at ``ONCOMING_LANE``.  A chunk covers ``CHUNK_STATIONS`` metres
of the path; its content depends only on (seed, chunk index), so any frame range
of a trajectory sees the same world, and a chunk can be dropped and rebuilt.

Vertices are float32 rows ``(x, y, z, u, v, layer, shade)``: world position [m],
texture coordinates, texture-array layer, and a Lambertian shade factor for a
fixed sun.

Every quad carries the direction its visible side faces (``facing``): the outside
of a building, car or post, the top of the ground.  Its triangles are wound
counter-clockwise seen from that side (right-hand normal towards the viewer), so
the renderer skips the triangles seen from behind, which the front faces hide
anyway.  A quad with ``facing`` 0 (sign boards, sprites, tree lines) is two-sided:
its triangles come twice, once with each winding.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from vodrnn.datasets.synthetic.path import RoadPath, centreline_tree
from vodrnn.datasets.synthetic.textures import LAYER

VERTEX_FLOATS = 7
CHUNK_STATIONS = 40
#: Road edges [m] (lateral, right of the camera track) and the lane layout.
ROAD = (-5.6, 1.9)
CENTRE_LINE = -1.85
ONCOMING_LANE = -3.75
KERB_HEIGHT = 0.12
PAVEMENT_WIDTH = 3.0
GROUND_WIDTH = 25.0
#: Parked cars only where the road bends less tightly than this radius [m].
NO_PARKING_RADIUS = 30.0
#: Fraction of chunk sides whose kerb-side strip is grass rather than paving.
GRASS_STRIP_FRACTION = 0.35
#: Buildings may not come closer than this to any road centre point [m].
BUILDING_CLEARANCE = 5.8
#: Distant scenery (tree lines, copses): lateral distance range [m], heights [m], clearance from
#: every road centre point [m], and the fraction of each chunk side that has it.
BACKDROP_LATERAL = (35.0, 110.0)
BACKDROP_HEIGHT = (4.0, 12.0)
BACKDROP_CLEARANCE = 30.0
BACKDROP_COVER = 0.8
#: Ground cells: a point of the ground belongs to the road whose centre line is nearest; it is
#: another stretch's when that one's centre line is nearer than this station's by this much [m]
#: (the centre line is sampled every metre), searched outward in steps of CELL_STEP [m].
CELL_TOLERANCE = 0.3
CELL_STEP = 0.25
#: Stations this far along the path [stations] or farther never share a view (see ``chunks_near``).
CELL_REACH = 300
#: Corner houses at tight bends: one tried every CORNER_EVERY stations, this far behind the
#: pavement, inside and outside the bend [m].
CORNER_EVERY = 8
CORNER_DEPTH = (14.0, 25.0)
#: Chunks kept around the camera: this far behind and ahead [m].
VIEW_BEHIND, VIEW_AHEAD = 40.0, 180.0
_SUN = np.array([0.45, -0.8, 0.35]) / np.linalg.norm([0.45, -0.8, 0.35])



def world_parameters() -> dict[str, object]:
    """The fixed layout of the street world [m], for the record in synth.json."""
    return {"road_lateral_m": list(ROAD), "centre_line_m": CENTRE_LINE, "oncoming_lane_m": ONCOMING_LANE,
            "kerb_height_m": KERB_HEIGHT, "pavement_width_m": PAVEMENT_WIDTH, "verge_width_m": GROUND_WIDTH,
            "grass_strip_fraction": GRASS_STRIP_FRACTION,
            "no_parking_radius_m": NO_PARKING_RADIUS,
            "building_clearance_m": BUILDING_CLEARANCE,
            "backdrop_lateral_m": list(BACKDROP_LATERAL), "backdrop_height_m": list(BACKDROP_HEIGHT), "chunk_length_m": CHUNK_STATIONS,
            "ground_cells": {"rule": "nearest centre line", "tolerance_m": CELL_TOLERANCE,
                             "reach_stations": CELL_REACH},
            "corner_houses": {"bend_radius_below_m": NO_PARKING_RADIUS, "every_m": CORNER_EVERY,
                             "depth_inside_outside_m": list(CORNER_DEPTH)},
            "view_behind_m": VIEW_BEHIND, "view_ahead_m": VIEW_AHEAD}


#: corners (Q, 4, 3) [m], texture coordinates (Q, 4, 2), layers (Q,), facing (Q, 3) (0: two-sided)
Quads = tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]
#: the two triangles of a quad (corners 0-1-2 and 0-2-3), with either winding
_WINDING = np.array([[0, 1, 2, 0, 2, 3], [0, 2, 1, 0, 3, 2]])


def mesh_from_quads(pos: NDArray[np.float64], uv: NDArray[np.float64], layer: NDArray[np.float64],
                    facing: NDArray[np.float64] | None = None) -> NDArray[np.float32]:
    """Triangle vertices (6 per one-sided quad, 12 per two-sided one, 7 floats each) from quads.

    ``pos`` (Q, 4, 3) corners, ``uv`` (Q, 4, 2) texture coordinates, ``layer`` (Q,) texture
    layers, ``facing`` (Q, 3) the direction each quad's visible side faces, or 0 (and None for
    all) for a two-sided quad.  The triangles of a one-sided quad are wound counter-clockwise
    seen from its visible side; a two-sided quad's second pair follows its first.
    """
    if len(pos) == 0:
        return np.zeros((0, VERTEX_FLOATS), np.float32)
    n = np.cross(pos[:, 1] - pos[:, 0], pos[:, 3] - pos[:, 0])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
    shade = 0.5 + 0.5 * np.abs(n @ _SUN)
    towards = np.zeros(len(pos)) if facing is None else np.einsum("qi,qi->q", n, facing)
    # one row of corner indices per drawn pair of triangles, in the quads' order
    quad = np.repeat(np.arange(len(pos)), np.where(towards == 0.0, 2, 1))
    first = np.r_[True, quad[1:] != quad[:-1]]
    winding = np.where(first, (towards[quad] < 0.0).astype(int), 1)
    idx = _WINDING[winding]
    v = np.empty((len(quad), 6, VERTEX_FLOATS), np.float32)
    v[..., 0:3] = pos[quad[:, None], idx]
    v[..., 3:5] = uv[quad[:, None], idx]
    v[..., 5] = np.asarray(layer)[quad][:, None]
    v[..., 6] = shade[quad][:, None]
    return v.reshape(-1, VERTEX_FLOATS)


def box_quads(bottom: NDArray[np.float64], up: NDArray[np.float64], z0: float, z1: float,
              layer: int, tile: tuple[float, float] | None, faces: tuple[int, ...] = (0, 1, 2, 3),
              uv_offset: tuple[float, float] = (0.0, 0.0)) -> Quads:
    """Vertical faces of a prism over ``bottom`` (4, 3) corners, from height ``z0`` to ``z1`` [m].

    Face i joins corners i and i+1 and faces away from the prism's axis.  ``tile`` =
    (width, height) [m] of one texture repeat, or None to stretch the texture once over
    each face (cars).
    """
    pos, uv = [], []
    centre = bottom.mean(axis=0)
    for i in faces:
        a, b = bottom[i], bottom[(i + 1) % 4]
        pos.append([a + z0 * up, b + z0 * up, b + z1 * up, a + z1 * up])
        if tile is None:
            uv.append([[0, 1], [1, 1], [1, 0], [0, 0]])
        else:
            w = np.linalg.norm(b - a) / tile[0]
            u0, v0 = uv_offset
            top = v0 + (z1 - z0) / tile[1]
            uv.append([[u0, top], [u0 + w, top], [u0 + w, v0], [u0, v0]])
    outward = np.array([(bottom[i] + bottom[(i + 1) % 4]) / 2 - centre for i in faces]).reshape(-1, 3)
    return np.array(pos, float), np.array(uv, float), np.full(len(faces), layer, float), outward


def convex(bottom: NDArray[np.float64], up: NDArray[np.float64]) -> bool:
    """Whether a footprint (4, 3) is a convex quadrilateral seen along ``up``.

    A block laid along a tight bend can fold over itself (its back edge shorter than the bend
    is deep); its walls would then show their inner sides, so such blocks are left out.
    """
    edges = np.roll(bottom, -1, axis=0) - bottom
    turns = np.cross(edges, np.roll(edges, -1, axis=0)) @ up
    return bool(np.all(turns > 0) or np.all(turns < 0))


def top_quad(bottom: NDArray[np.float64], up: NDArray[np.float64], z: float, layer: int,
             tile: tuple[float, float] | None) -> Quads:
    """The flat top of a prism over ``bottom`` (4, 3) corners at height ``z`` [m], facing up.

    ``tile`` = (length, width) [m] of one texture repeat along edges 0-1 and 0-3, or None to
    stretch the texture once over it.
    """
    scale = (1.0, 1.0) if tile is None else (np.linalg.norm(bottom[1] - bottom[0]) / tile[0],
                                             np.linalg.norm(bottom[3] - bottom[0]) / tile[1])
    uv = np.array([[[0, 0], [1, 0], [1, 1], [0, 1]]], float) * scale
    return (bottom + z * up)[None], uv, np.array([float(layer)]), np.asarray(up, float)[None]


def car_quads(centre: NDArray[np.float64], forward: NDArray[np.float64], right: NDArray[np.float64],
              up: NDArray[np.float64], layer: int) -> Quads:
    """A car (body and cabin boxes, 4.3 m x 1.8 m x 1.45 m) standing at ``centre`` facing ``forward``."""
    parts = []
    for half_l, half_w, z0, z1, lay in ((2.15, 0.9, 0.0, 0.95, layer),
                                        (1.1, 0.75, 0.95, 1.45, LAYER["car_glass"])):
        f, r = half_l * forward, half_w * right
        bottom = np.array([centre - f - r, centre + f - r, centre + f + r, centre - f + r])
        parts += [box_quads(bottom, up, z0, z1, lay, None), top_quad(bottom, up, z1, lay, None)]
    return _concat(parts)


def _concat(parts: list[Quads]) -> Quads:
    parts = [p for p in parts if len(p[0])]
    if not parts:
        return np.zeros((0, 4, 3)), np.zeros((0, 4, 2)), np.zeros(0), np.zeros((0, 3))
    return tuple(np.concatenate([p[i] for p in parts]) for i in range(4))


@dataclass(frozen=True)
class MovingCar:
    """A car in the oncoming lane: at arc length ``meet_s`` [m] at time ``meet_t`` [s], speed [m/s]."""

    meet_s: float
    meet_t: float
    speed: float
    layer: int


class World:
    """The street world along ``path``, deterministic given ``seed``.

    Parameters
    ----------
    path : RoadPath
        Road stations under the trajectory.
    seed : int
        World seed.
    frame_times : (N,) times of the trajectory frames [s] (to time the moving cars).
    moving_cars_per_km : float
        Oncoming cars met per kilometre driven.
    """

    def __init__(self, path: RoadPath, seed: int, frame_times: NDArray[np.float64],
                 moving_cars_per_km: float) -> None:
        self.path = path
        self.seed = seed
        self._centre_tree: cKDTree = centreline_tree(path, CENTRE_LINE)
        self._cell_cache: dict[int, tuple[NDArray[np.float64], NDArray[np.float64], frozenset[int]]] = {}
        self._nearby_cache: dict[int, tuple[cKDTree, int]] = {}
        self.traffic = self._make_traffic(frame_times, moving_cars_per_km)

    def _make_traffic(self, times: NDArray[np.float64], per_km: float) -> list[MovingCar]:
        rng = np.random.default_rng([self.seed, 424242])
        length = float(self.path.frame_s[-1])
        n = rng.poisson(per_km * max(length, 1.0) / 1000.0)
        meet_s = np.sort(rng.uniform(0.0, length + 100.0, n))
        s, t = self.path.frame_s, times
        keep = np.concatenate([[True], np.diff(s) > 1e-6])
        meet_t = np.interp(meet_s, s[keep], t[keep]) if keep.sum() > 1 else np.full(n, t[0])
        cars = []
        for ms, mt in zip(meet_s, meet_t):
            cars.append(MovingCar(float(ms), float(mt), float(rng.uniform(7.0, 14.0)),
                                  LAYER[f"car{rng.integers(4)}"]))
        return cars

    # -- chunks -------------------------------------------------------------------------------
    def chunks_near(self, s: float) -> list[int]:
        """Indices of the chunks a camera at arc length ``s`` [m] needs: those within the view range
        along the path, and the chunks of other stretches that own ground cut out of them."""
        n_chunks = (len(self.path.s) - 2) // CHUNK_STATIONS + 1
        lo = int((self.path.index(s - VIEW_BEHIND)) // CHUNK_STATIONS)
        hi = int((self.path.index(s + VIEW_AHEAD)) // CHUNK_STATIONS)
        along = range(max(lo, 0), min(hi, n_chunks - 1) + 1)
        return sorted(set(along).union(*(self._cells(i)[2] for i in along)))

    def _stations(self, index: int) -> tuple[int, int]:
        """First and last station of chunk ``index``."""
        j0 = index * CHUNK_STATIONS
        return j0, min(j0 + CHUNK_STATIONS, len(self.path.s) - 1)

    def chunk_mesh(self, index: int) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
        """Vertices of chunk ``index`` (stations ``40 index`` .. ``40 (index + 1)``): opaque, cut-out (foliage)."""
        rng = np.random.default_rng([self.seed, index])
        j0, j1 = self._stations(index)
        ground = self._ground(rng, index)
        parts = []
        for side in (+1, -1):
            parts += self._roadside(rng, j0, j1, side)
            parts += self._corner_houses(np.random.default_rng([self.seed, index, side + 2]), j0, j1, side)
        parts += ground  # occluders first: the depth test then skips the ground hidden behind them
        for side in (+1, -1):
            parts.append(self._backdrop(rng, j0, j1, side))
        vertices = mesh_from_quads(*_concat(parts))
        cut = vertices[:, 5] == LAYER["foliage"]
        return vertices[~cut], vertices[cut]

    def _strip(self, j0: int, j1: int, a, b, h: float, layer: int, tile: float) -> Quads:
        """Quads between stations j0..j1 from lateral ``a`` to ``b`` (scalars or per-station) at height h.

        Texture coordinates are world (x, z) / ``tile`` [m]: overlapping strips on the inside of a
        bend then show the same texels, so the overlap cannot flicker.
        """
        p = self.path
        sl = slice(j0, j1 + 1)
        a = np.broadcast_to(np.asarray(a, float), (j1 + 1 - j0,))[:, None]
        b = np.broadcast_to(np.asarray(b, float), (j1 + 1 - j0,))[:, None]
        left = p.centre[sl] + a * p.right[sl] + h * p.up[sl]
        right = p.centre[sl] + b * p.right[sl] + h * p.up[sl]
        pos = np.stack([left[:-1], right[:-1], right[1:], left[1:]], axis=1)
        width = (b - a)[:, 0]
        keep = (width[:-1] > 1e-6) | (width[1:] > 1e-6)  # strips cut away by a ground cell
        pos = pos[keep]
        return pos, pos[..., [0, 2]] / tile, np.full(len(pos), layer, float), p.up[sl][:-1][keep]

    def _kerb(self, j0: int, j1: int, lateral: float, owned: NDArray[np.bool_]) -> Quads:
        """Kerb faces along stations j0..j1 at ``lateral`` [m], where both ends are ``owned`` (per station)."""
        p = self.path
        sl = slice(j0, j1 + 1)
        base = p.centre[sl] + lateral * p.right[sl]
        top = base + KERB_HEIGHT * p.up[sl]
        pos = np.stack([base[:-1], base[1:], top[1:], top[:-1]], axis=1)
        s = p.s[sl]
        uv = np.stack([np.stack([s[:-1], s[1:], s[1:], s[:-1]], 1) / 2.0,
                       np.tile([0.0, 0.0, 0.25, 0.25], (len(s) - 1, 1))], axis=-1)
        keep = owned[:-1] & owned[1:]
        road = -np.sign(lateral - CENTRE_LINE) * p.right[sl][:-1]  # the face looks onto the road
        return pos[keep], uv[keep], np.full(int(keep.sum()), LAYER["kerb"], float), road[keep]

    def _cells(self, index: int) -> tuple[NDArray[np.float64], NDArray[np.float64], frozenset[int]]:
        """Ground cells of chunk ``index``: the lateral extent [m] its stations own on the left and
        on the right, and the chunks that own the ground cut away from it.

        A point of the ground belongs to the road whose centre line is nearest.  Where the
        trajectory comes back along or beside a road it drove before (a U-turn onto the other
        carriageway, a loop driven twice), each stretch draws its road, kerbs and verges only
        on its own side of the line halfway between the two centre lines: a raised verge then
        never covers the other stretch's road, and two surfaces never fight for one pixel.
        The boundary is found by stepping outward from the centre line and interpolating where
        another centre line becomes nearer.
        """
        if index in self._cell_cache:
            return self._cell_cache[index]
        p = self.path
        j0, j1 = self._stations(index)
        sl = slice(j0, j1 + 1)
        tree, lo = self._nearby_centres(index)
        extents, owners = [], set()
        for side, edge in ((-1, ROAD[0]), (+1, ROAD[1])):
            reach = abs(edge - CENTRE_LINE) + PAVEMENT_WIDTH + GROUND_WIDTH
            offsets = np.arange(0.0, reach + CELL_STEP, CELL_STEP)
            points = p.centre[sl, None] + (CENTRE_LINE + side * offsets)[None, :, None] * p.right[sl, None]
            d, nearest = tree.query(points.reshape(-1, 3))
            nearest = nearest + lo
            margin = d.reshape(points.shape[:2]) - offsets + CELL_TOLERANCE  # < 0: another road's
            foreign = margin < 0
            owners.update((nearest[foreign.ravel()] // CHUNK_STATIONS).tolist())
            k = np.maximum(np.where(foreign.any(axis=1), foreign.argmax(axis=1), len(offsets) - 1), 1)
            rows = np.arange(len(k))
            m0, m1 = margin[rows, k - 1], margin[rows, k]
            cut = offsets[k - 1] + CELL_STEP * np.where(m1 < 0, m0 / np.maximum(m0 - m1, 1e-9), 1.0)
            extents.append(CENTRE_LINE + side * cut)
        owners.discard(index)
        self._cell_cache[index] = (extents[0], extents[1], frozenset(owners))
        return self._cell_cache[index]

    def _nearby_centres(self, index: int) -> tuple[cKDTree, int]:
        """KD-tree of the centre-line points within ``CELL_REACH`` stations of chunk ``index``, and
        the station of its first point.

        Only stretches near in arc length share a view with the chunk; a far revisit (a loop
        closed kilometres later) is never loaded with it, and disagrees with it in height and
        attitude by the ground truth's drift, so it does not cut the chunk's ground cells.
        """
        if index not in self._nearby_cache:
            j0, j1 = self._stations(index)
            lo, hi = max(j0 - CELL_REACH, 0), min(j1 + CELL_REACH, len(self.path.s) - 1)
            centres = self.path.centre[lo:hi + 1] + CENTRE_LINE * self.path.right[lo:hi + 1]
            self._nearby_cache[index] = (cKDTree(centres), lo)
        return self._nearby_cache[index]

    def _owned(self, index: int, point: NDArray[np.float64], lateral: float) -> bool:
        """Whether a ground point of chunk ``index``, ``lateral`` metres right of the track, lies in
        the chunk's ground cell (no nearby stretch's centre line is nearer)."""
        d, _ = self._nearby_centres(index)[0].query(point)
        return bool(d >= abs(lateral - CENTRE_LINE) - CELL_TOLERANCE)

    def _ground(self, rng: np.random.Generator, index: int) -> list[Quads]:
        p = self.path
        j0, j1 = self._stations(index)
        left, right, _ = self._cells(index)

        def strip(a, b, h: float, layer: int, tile: float) -> Quads:
            return self._strip(j0, j1, np.clip(a, left, right), np.clip(b, left, right), h, layer, tile)

        asphalt = LAYER["asphalt_worn" if rng.random() < 0.4 else "asphalt"]
        parts = [strip(ROAD[0], ROAD[1], 0.0, asphalt, 5.0)]
        # Lane markings: dashed centre line (3 m dash, 6 m gap), solid edge lines.
        for j in range(j0, j1):
            if int(np.rint(p.s[j])) % 9 < 3:
                parts.append(self._strip(j, j + 1, CENTRE_LINE - 0.06, CENTRE_LINE + 0.06, 0.01,
                                         LAYER["marking"], 2.0))
        for lat in (ROAD[0] + 0.25, ROAD[1] - 0.2):
            parts.append(strip(lat - 0.06, lat + 0.06, 0.01, LAYER["marking"], 2.0))
        for lat in ROAD:
            parts.append(self._kerb(j0, j1, lat, (left <= lat) & (lat <= right)))
        # Pavements and verges; on the inside of a bend the verge is cut short so it does not fold over.
        kappa = p.curvature[j0:j1 + 1]
        inside = np.where(np.abs(kappa) > 1e-4, 0.7 / np.maximum(np.abs(kappa), 1e-4), 1e4)
        for side in (+1, -1):
            edge = ROAD[1] if side > 0 else ROAD[0]
            limit = np.where(np.sign(kappa) == side, inside, 1e4)
            walk = edge + side * np.minimum(PAVEMENT_WIDTH, limit)
            far = edge + side * np.maximum(np.minimum(PAVEMENT_WIDTH + GROUND_WIDTH, limit),
                                           np.abs(walk - edge))
            verge = LAYER["grass" if rng.random() < 0.6 else "gravel"]
            # Suburban streets often have a grass strip along the kerb instead of a paved walk.
            walk_layer = LAYER["grass" if rng.random() < GRASS_STRIP_FRACTION else "pavement"]
            lo_w, hi_w = (edge, walk) if side > 0 else (walk, edge)
            lo_g, hi_g = (walk, far) if side > 0 else (far, walk)
            parts.append(strip(lo_w, hi_w, KERB_HEIGHT, walk_layer, 4.0))
            parts.append(strip(lo_g, hi_g, KERB_HEIGHT, verge, 6.0))
        return parts

    def _footprint(self, j: int, jb: int, side: int, front: float, back: float
                   ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Ground corners (4, 3) of a block along stations j..jb between laterals ``front`` and
        ``back`` [m], ordered so that face 0 (the front) reads left to right from the road; and up."""
        p = self.path
        ja, jz = (jb, j) if side > 0 else (j, jb)
        bottom = np.array([p.centre[ja] + front * p.right[ja], p.centre[jz] + front * p.right[jz],
                           p.centre[jz] + back * p.right[jz], p.centre[ja] + back * p.right[ja]])
        return bottom, p.up[(j + jb) // 2]

    def _clear_of_road(self, bottom: NDArray[np.float64]) -> bool:
        """Whether a footprint (4, 3) (its corners, front midpoint and centre) keeps clear of the road."""
        probe = np.vstack([bottom, (bottom[0] + bottom[1]) / 2, bottom.mean(axis=0)])
        d, _ = self._centre_tree.query(probe)
        return bool(np.all(d >= BUILDING_CLEARANCE))

    def _backdrop(self, rng: np.random.Generator, j0: int, j1: int, side: int) -> Quads:
        """Tree lines far beyond the verge on one side: an irregular skyline at 35-110 m.

        Real streets are never open to an empty horizon: woods, hills and farmsteads
        give KITTI frames distant, low-parallax features across the whole width, which
        keep the rotation well determined when near features cluster on one side.
        Each segment is a vertical strip whose top follows random knot heights; it
        reaches 8 m below the road so that no sky shows between it and the verge, and
        strips that would come closer than BACKDROP_CLEARANCE to the road (the inside
        of bends) are left out.
        """
        p = self.path
        parts: list[Quads] = []
        j = j0
        while j < j1:
            n = int(rng.integers(8, 24))
            jb = min(j + n, j1)
            if rng.random() < BACKDROP_COVER:
                knots = np.arange(j, jb + 1, 2)
                lateral = side * rng.uniform(*BACKDROP_LATERAL)
                # crowns rise and fall over tens of metres: a random walk kept within the range
                walk = rng.uniform(*BACKDROP_HEIGHT) + np.cumsum(rng.normal(0.0, 0.7, len(knots)))
                height = np.clip(walk, *BACKDROP_HEIGHT)
                base = p.centre[knots] + lateral * p.right[knots]
                d, _ = self._centre_tree.query(base)
                top, bottom = base + height[:, None] * p.up[knots], base - 8.0 * p.up[knots]
                pos = np.stack([bottom[:-1], bottom[1:], top[1:], top[:-1]], axis=1)
                u = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(base, axis=0), axis=1))] / 8.0
                v = np.stack([np.full_like(height, 1.0), -height / 8.0], axis=1)
                uv = np.stack([np.stack([u[:-1], v[:-1, 0]], 1), np.stack([u[1:], v[1:, 0]], 1),
                               np.stack([u[1:], v[1:, 1]], 1), np.stack([u[:-1], v[:-1, 1]], 1)], axis=1)
                keep = (d[:-1] >= BACKDROP_CLEARANCE) & (d[1:] >= BACKDROP_CLEARANCE)
                parts.append((pos[keep], uv[keep], np.full(int(keep.sum()), LAYER["treeline"], float),
                              np.zeros((int(keep.sum()), 3))))
            j = jb
        return _concat(parts)

    def _roadside(self, rng: np.random.Generator, j0: int, j1: int, side: int) -> list[Quads]:
        """Buildings, poles, signs, trees and parked cars on one side (+1 right, -1 left).

        Objects outside the chunk's ground cell (:meth:`_owned`) are left out after they are
        drawn from ``rng``, so that leaving one out does not change the rest of the chunk.
        """
        p = self.path
        index = j0 // CHUNK_STATIONS
        urban = rng.random() < 0.6
        kerb = ROAD[1] if side > 0 else ROAD[0]
        walk_edge = kerb + side * PAVEMENT_WIDTH
        parts: list[Quads] = []
        # Buildings: a row along the chunk with gaps; each is clipped to the chunk.
        j = j0 + int(rng.integers(0, 4))
        while j < j1 - 4:
            if rng.random() < (0.12 if urban else 0.45):
                j += int(rng.uniform(3, 8) if urban else rng.uniform(4, 15))
                continue
            length = int(rng.uniform(10, 25) if urban else rng.uniform(8, 14))
            jb = min(j + length, j1)
            setback = rng.uniform(0.0, 1.5) if urban else rng.uniform(2.0, 6.0)
            height = rng.uniform(9.0, 20.0) if urban else rng.uniform(5.0, 9.0)
            front = walk_edge + side * setback
            bottom, up = self._footprint(j, jb, side, front, front + side * 10.0)
            facade = LAYER[f"facade{rng.integers(8)}"]
            shop = LAYER[f"shop{rng.integers(4)}"] if urban and rng.random() < 0.6 else None
            offset = (float(rng.uniform(0, 1)), float(rng.uniform(0, 1)))
            if self._clear_of_road(bottom) and convex(bottom, up):
                # Face 0 (front) faces the road, faces 1 and 3 are the ends, 2 the back (seen past
                # a bend); a flat roof closes the block for a camera looking down from a hill.
                z_shop = 4.0 if shop is not None else -0.5
                parts.append(box_quads(bottom, up, z_shop, height, facade, (12.0, 12.0), (0, 1, 2, 3), offset))
                parts.append(top_quad(bottom, up, height, LAYER["gravel"], (6.0, 6.0)))
                if shop is not None:
                    parts.append(box_quads(bottom, up, -0.5, 4.0, shop, (12.0, 4.0), (0,)))
                    parts.append(box_quads(bottom, up, -0.5, 4.0, facade, (12.0, 12.0), (1, 2, 3)))
                if not urban and rng.random() < 0.5:  # front-garden hedge (left out where a bend folds it)
                    hedge = front - side * 1.0
                    hb = np.array([p.centre[j] + hedge * p.right[j], p.centre[jb] + hedge * p.right[jb],
                                   p.centre[jb] + (hedge + side * 0.6) * p.right[jb],
                                   p.centre[j] + (hedge + side * 0.6) * p.right[j]])
                    # closed on top: the camera (1.65 m) looks down onto a hedge of 1.3 m
                    if convex(hb, up):
                        parts += [box_quads(hb, up, 0.0, 1.3, LAYER["hedge"], (3.0, 1.5)),
                                  top_quad(hb, up, 1.3, LAYER["hedge"], (3.0, 1.5))]
            j = jb + (0 if urban else int(rng.integers(2, 6)))
        kerbside: list[Quads] = []
        # Street lamps, some with a sign board facing the traffic.
        s = p.s[j0] + rng.uniform(0, 30)
        while s < p.s[j1]:
            base = p.point(s, walk_edge - side * 0.4)
            owned = self._owned(index, base, walk_edge - side * 0.4)
            if owned:
                kerbside.append(self._post(base, p.heading(s), p.up[p.index(s)], 0.16, 7.0))
            if rng.random() < 0.3 and owned:
                kerbside.append(self._board(base - 0.1 * p.heading(s), p.heading(s), p.up[p.index(s)],
                                            0.9, 2.2, 3.1, LAYER[f"sign{rng.integers(3)}"]))
            s += rng.uniform(25, 40)
        # Trees near the back of the pavement (more in suburban streets).
        s = p.s[j0] + rng.uniform(0, 10)
        while s < p.s[j1]:
            if rng.random() < (0.35 if urban else 0.8):
                base = p.point(s, walk_edge - side * 0.9)
                tree = self._tree(rng, base, p.heading(s), p.up[p.index(s)])
                if self._owned(index, base, walk_edge - side * 0.9):
                    kerbside.append(tree)
            s += rng.uniform(8, 18)
        # Billboards in suburban set-backs.
        if not urban and rng.random() < 0.5:
            sb = p.s[j0] + rng.uniform(0, CHUNK_STATIONS)
            base = p.point(sb, walk_edge + side * 1.5)
            board = self._board(base - 0.08 * p.heading(sb), p.heading(sb), p.up[p.index(sb)],
                                2.4, 1.8, 3.6, LAYER[f"sign{rng.integers(3)}"])
            if self._owned(index, base, walk_edge + side * 1.5):
                kerbside += [self._post(base, p.heading(sb), p.up[p.index(sb)], 0.12, 2.0), board]
        # Parked cars half on the pavement, in gaps of random length.
        cars: list[Quads] = []
        s = p.s[j0] + rng.uniform(0, 6)
        while s < p.s[j1] - 2.5:
            # No parking at junction corners (German StVO: not within 5 m of a junction): none where
            # the road bends tighter than NO_PARKING_RADIUS within a car length.
            bend = np.abs(p.curvature[p.index(s - 5.0):p.index(s + 5.0) + 1]).max()
            if rng.random() < (0.6 if urban else 0.45) and bend < 1.0 / NO_PARKING_RADIUS:
                lat = kerb + side * 1.0
                centre = p.point(s, lat, KERB_HEIGHT * 0.5)
                f = p.heading(s)
                car = car_quads(centre, f, p.right[p.index(s)], p.up[p.index(s)], LAYER[f"car{rng.integers(4)}"])
                if all(self._owned(index, centre + end * f, lat) for end in (-2.2, 0.0, 2.2)):
                    cars.append(car)
                s += 4.3 + rng.uniform(0.8, 2.5)
            else:
                s += rng.uniform(4, 12)
        return cars + kerbside + parts  # nearest the road first: they hide parts of what is behind

    def _corner_houses(self, rng: np.random.Generator, j0: int, j1: int, side: int) -> list[Quads]:
        """Houses in the corner plots of a tight bend, on one side (+1 right, -1 left).

        The world is built along the driven road only, so a bend tighter than
        ``NO_PARKING_RADIUS`` (a junction) used to show bare ground and sky: on the inside the
        rows of buildings stop (their footprints would fold over the road) and the distant tree
        lines keep clear of every road; straight ahead, where the camera looks halfway round
        the bend, lies the outside corner, which belongs to the crossing street that is not
        built.  A turning camera then saw features on one side only (05/508, 09/1502: 0.6-0.8
        deg).  Real corners are built up: every ``CORNER_EVERY`` m of such a bend a house (6-10 m square,
        4-8 m high, its front parallel to the road) is tried at a random depth behind the
        pavement (inside up to ``CORNER_DEPTH[0]``, outside up to ``CORNER_DEPTH[1]`` metres),
        and kept where it stands clear of every road and in this road's ground cell.  (Trees
        there, drawn as alpha-cut crossed sprites with aliased outlines, made the VO worse.)
        """
        p = self.path
        index = j0 // CHUNK_STATIONS
        walk_edge = (ROAD[1] if side > 0 else ROAD[0]) + side * PAVEMENT_WIDTH
        parts: list[Quads] = []
        for j in range(j0, j1, CORNER_EVERY):
            if abs(p.curvature[j]) < 1.0 / NO_PARKING_RADIUS:
                continue
            reach = CORNER_DEPTH[0] if np.sign(p.curvature[j]) == side else CORNER_DEPTH[1]
            width, height = rng.uniform(6.0, 10.0), rng.uniform(4.0, 8.0)
            front = walk_edge + side * rng.uniform(1.0, max(reach - width, 1.5))
            back = front + side * width
            f, r, c = p.forward[j], p.right[j], p.centre[j]
            ahead, behind = (0.5 * width, -0.5 * width) if side > 0 else (-0.5 * width, 0.5 * width)
            bottom = np.array([c + ahead * f + front * r, c + behind * f + front * r,
                               c + behind * f + back * r, c + ahead * f + back * r])
            house = box_quads(bottom, p.up[j], -0.5, height, LAYER[f"facade{rng.integers(8)}"], (12.0, 12.0),
                              (0, 1, 2, 3), (float(rng.uniform(0, 1)), float(rng.uniform(0, 1))))
            centre = bottom.mean(axis=0)
            if self._clear_of_road(bottom) and self._owned(index, centre, 0.5 * (front + back)):
                parts += [house, top_quad(bottom, p.up[j], height, LAYER["gravel"], (6.0, 6.0))]
        return parts

    @staticmethod
    def _post(base, forward, up, width: float, height: float, layer: int = LAYER["metal"]) -> Quads:
        right = np.cross(forward, up)
        f, r = 0.5 * width * forward, 0.5 * width * right
        bottom = np.array([base - f - r, base + f - r, base + f + r, base - f + r])
        return box_quads(bottom, up, 0.0, height, layer, (1.0, 4.0))

    @staticmethod
    def _board(centre, forward, up, width: float, z0: float, z1: float, layer: int) -> Quads:
        """A sign board facing oncoming traffic (normal = -forward), ``width`` wide from z0 to z1 [m]."""
        right = np.cross(forward, up)
        a, b = centre - 0.5 * width * right, centre + 0.5 * width * right
        pos = np.array([[a + z0 * up, b + z0 * up, b + z1 * up, a + z1 * up]])
        return pos, np.array([[[0, 1], [1, 1], [1, 0], [0, 0]]], float), np.array([float(layer)]), np.zeros((1, 3))

    def _tree(self, rng: np.random.Generator, base, forward, up) -> Quads:
        trunk = self._post(base, forward, up, 0.25, 3.0, LAYER["bark"])
        size, z = rng.uniform(3.0, 5.5), rng.uniform(2.0, 2.8)
        right = np.cross(forward, up)
        angle = rng.uniform(0, np.pi / 2)
        d1 = np.cos(angle) * right + np.sin(angle) * forward
        pos = []
        for d in (d1, np.cross(up, d1)):  # two crossed vertical sprites
            a, b = base - 0.5 * size * d, base + 0.5 * size * d
            pos.append([a + z * up, b + z * up, b + (z + size) * up, a + (z + size) * up])
        uv = np.tile(np.array([[0, 1], [1, 1], [1, 0], [0, 0]], float), (len(pos), 1, 1))
        return _concat([trunk, (np.array(pos), uv, np.full(len(pos), LAYER["foliage"], float),
                                np.zeros((len(pos), 3)))])

    # -- traffic ------------------------------------------------------------------------------
    def traffic_mesh(self, t: float, camera_s: float) -> NDArray[np.float32]:
        """Vertices of the oncoming cars within view at time ``t`` [s] (camera at arc length ``camera_s``)."""
        parts = []
        lo, hi = camera_s - 20.0, camera_s + VIEW_AHEAD - 30.0
        for car in self.traffic:
            s = car.meet_s - car.speed * (t - car.meet_t)
            if lo < s < hi:
                i = self.path.index(s)
                parts.append(car_quads(self.path.point(s, ONCOMING_LANE), -self.path.forward[i],
                                       -self.path.right[i], self.path.up[i], car.layer))
        return mesh_from_quads(*_concat(parts))
