"""Grid navigation: free-space components, straight-line checks, grid paths and path lengths.

Robots drive only through free cells. A straight segment is allowed when every cell it touches
is free (corner-touching cells included, so no corner is cut); otherwise the route is the
shortest 8-connected grid path (no corner cutting, scipy's Dijkstra), shortened by keeping only
the waypoints that a straight free segment cannot skip.
"""

from collections import OrderedDict
import math

import numpy as np
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

DISTANCE_CACHE_BYTES = 32 * 2**20  # grid distance fields kept per Navigator (see distances)
SNAP_CELLS = 2.0  # [cells] a pose estimate this close to the free map is planned from it
_NEIGHBOURS = ((1, 0), (0, 1), (1, 1), (1, -1))  # half of the 8-neighbourhood; edges are symmetric


class Navigator:
    """Paths on an OccupancyGrid; built once per map."""

    def __init__(self, occupancy):
        self.occ = occupancy
        self.free = occupancy.free
        self.res = float(occupancy.resolution)
        self.origin = np.asarray(occupancy.origin, dtype=np.float64)
        nx, ny = self.free.shape
        # 4-connected components: with no corner cutting, 8-connected moves join the same sets
        self.labels, self.n_components = ndimage.label(self.free)
        self._graph = None
        self._ids = np.arange(nx * ny).reshape(nx, ny)
        self._nearest = None
        # grid distances from recent source cells: a robot asks again from the cell it turned
        # in place in, and a decision needs them twice (battery, path move cost); at most
        # DISTANCE_CACHE_BYTES of them, least recently used first out
        self._distances = OrderedDict()  # source id -> (limit [m], (nx, ny) distances [m])
        self._cache_size = max(1, DISTANCE_CACHE_BYTES // (8 * nx * ny))

    @property
    def graph(self):
        """Return the (nx*ny, nx*ny) sparse graph of 8-connected free cells [m]."""
        if self._graph is None:
            f = self.free
            nx, ny = f.shape
            ii, jj = np.nonzero(f)
            rows, cols, w = [], [], []
            for dx, dy in _NEIGHBOURS:
                i2, j2 = ii + dx, jj + dy
                ok = (i2 < nx) & (j2 >= 0) & (j2 < ny)
                ok[ok] = f[i2[ok], j2[ok]]
                if dx and dy:  # a diagonal step needs both side cells free (no corner cutting)
                    ok[ok] = f[ii[ok] + dx, jj[ok]] & f[ii[ok], jj[ok] + dy]
                a = ii[ok] * ny + jj[ok]
                b = i2[ok] * ny + j2[ok]
                step = self.res * (math.sqrt(2.0) if dx and dy else 1.0)
                rows += [a, b]
                cols += [b, a]
                w += [np.full(len(a), step)] * 2
            n = nx * ny
            self._graph = coo_matrix((np.concatenate(w), (np.concatenate(rows),
                                                          np.concatenate(cols))),
                                     shape=(n, n)).tocsr()
        return self._graph

    def cell_of(self, xy):
        """Return the (2,) int cell of a planar point [m]."""
        return np.floor((np.asarray(xy, dtype=np.float64) - self.origin) / self.res).astype(int)

    def cell_centre(self, cell):
        """Return the centre (..., 2) [m] of cell(s)."""
        return self.origin + (np.asarray(cell, dtype=np.float64) + 0.5) * self.res

    def is_free_xy(self, xy):
        """Return True when the point xy [m] lies in a free cell."""
        c = self.cell_of(xy)
        nx, ny = self.free.shape
        return bool(0 <= c[0] < nx and 0 <= c[1] < ny and self.free[c[0], c[1]])

    def nearest_free(self, xy):
        """Return (cell (2,) int of the free cell nearest to the cell of xy [m], its distance
        [cells]); the cell itself when it is free. None when the map has no free cell."""
        if not self.free.any():
            return None
        if self._nearest is None:
            dist, idx = ndimage.distance_transform_edt(~self.free, return_indices=True)
            self._nearest = (dist, idx)
        dist, idx = self._nearest
        nx, ny = self.free.shape
        c = np.clip(self.cell_of(xy), 0, [nx - 1, ny - 1])
        out = np.array([idx[0][c[0], c[1]], idx[1][c[0], c[1]]])
        return out, float(dist[c[0], c[1]]) + float(np.hypot(*(self.cell_of(xy) - c)))

    def snap(self, xy, max_cells):
        """Return xy (2,) [m] itself when it lies on a free cell, else the centre of the
        nearest free cell if that is within ``max_cells`` cells, else None."""
        xy = np.asarray(xy, dtype=np.float64)
        if self.is_free_xy(xy):
            return xy
        near = self.nearest_free(xy)
        if near is None or near[1] > max_cells:
            return None
        return self.cell_centre(near[0])

    def route_from(self, xy, goal, max_cells):
        """Return the route (K, 2) [m] from xy, which may lie just off the free map (a pose
        estimate next to a wall): through ``snap``, starting at xy itself. None if none."""
        xy = np.asarray(xy, dtype=np.float64)
        start = self.snap(xy, max_cells)
        if start is None:
            return None
        route = self.route(start, goal)
        if route is None or start is xy:
            return route
        return np.vstack([xy, route])

    def reachable(self, xy):
        """Return (nx, ny) bool: free cells connected to the cell of xy (all False if not free)."""
        if not self.is_free_xy(xy):
            return np.zeros_like(self.free)
        c = self.cell_of(xy)
        return self.labels == self.labels[c[0], c[1]]

    def segment_free(self, a, b):
        """Return True when every cell the segment a -> b [m] touches is free."""
        return self.first_blocked(a, b) is None

    def first_blocked(self, a, b):
        """Return the fraction u in [0, 1] where a -> b first touches a non-free cell, or None.

        A 2D DDA walks the cells in order; where the segment passes exactly through a cell
        corner both side cells are checked too.
        """
        a = (np.asarray(a, dtype=np.float64) - self.origin) / self.res
        b = (np.asarray(b, dtype=np.float64) - self.origin) / self.res
        nx, ny = self.free.shape

        def blocked(i, j):
            return not (0 <= i < nx and 0 <= j < ny and self.free[i, j])

        i, j = int(math.floor(a[0])), int(math.floor(a[1]))
        gi, gj = int(math.floor(b[0])), int(math.floor(b[1]))
        if blocked(i, j):
            return 0.0
        d = b - a
        si = 1 if d[0] > 0 else -1
        sj = 1 if d[1] > 0 else -1
        tx = ((i + (si > 0)) - a[0]) / d[0] if d[0] != 0 else math.inf
        ty = ((j + (sj > 0)) - a[1]) / d[1] if d[1] != 0 else math.inf
        dtx = abs(1.0 / d[0]) if d[0] != 0 else math.inf
        dty = abs(1.0 / d[1]) if d[1] != 0 else math.inf
        for _ in range(abs(gi - i) + abs(gj - j) + 2):
            if (i, j) == (gi, gj):
                return None
            t = min(tx, ty)
            if t > 1.0:
                return None
            if abs(tx - ty) < 1e-12:  # through a corner: the two side cells count too
                if blocked(i + si, j) or blocked(i, j + sj):
                    return t
                i, j = i + si, j + sj
                tx += dtx
                ty += dty
            elif tx < ty:
                i += si
                tx += dtx
            else:
                j += sj
                ty += dty
            if blocked(i, j):
                return t
        return None

    def distances(self, xy, limit=np.inf):
        """Return (nx, ny) path lengths [m] from xy to every cell centre (inf if unreachable).

        The length is |xy - its cell centre| plus the grid path between cell centres.
        """
        c = self.cell_of(xy)
        nx, ny = self.free.shape
        if not self.is_free_xy(xy):
            return np.full((nx, ny), np.inf)
        src = int(self._ids[c[0], c[1]])
        return self._grid_distances(src, limit) + float(
            np.hypot(*(np.asarray(xy) - self.cell_centre(c))))

    def _grid_distances(self, src, limit):
        """Return (nx, ny) grid path lengths [m] between cell centres from cell id ``src``, inf
        beyond ``limit``: from the cache when it holds a search at least that far (Dijkstra's
        lengths within a limit are those of the unlimited search, exactly)."""
        hit = self._distances.get(src)
        if hit is not None and hit[0] >= limit:
            self._distances.move_to_end(src)
            dist = hit[1]
            return dist if hit[0] == limit else np.where(dist <= limit, dist, np.inf)
        dist = dijkstra(self.graph, indices=src, limit=limit).reshape(self.free.shape)
        dist.flags.writeable = False  # shared by the callers of the cache
        self._distances[src] = (limit, dist)
        self._distances.move_to_end(src)
        while len(self._distances) > self._cache_size:
            self._distances.popitem(last=False)
        return dist

    def route(self, a, b):
        """Return the waypoints (K, 2) [m] from a to b, or None when b cannot be reached.

        K = 2 (straight) when the segment is free; otherwise the shortened grid path.
        """
        a = np.asarray(a, dtype=np.float64)
        b = np.asarray(b, dtype=np.float64)
        if not (self.is_free_xy(a) and self.is_free_xy(b)):
            return None
        if self.segment_free(a, b):
            return np.array([a, b])
        ca, cb = self.cell_of(a), self.cell_of(b)
        if self.labels[ca[0], ca[1]] != self.labels[cb[0], cb[1]]:
            return None
        src = int(self._ids[ca[0], ca[1]])
        dst = int(self._ids[cb[0], cb[1]])
        _, pred = dijkstra(self.graph, indices=src, return_predecessors=True)
        if pred[dst] < 0 and src != dst:
            return None
        cells = [dst]
        while cells[-1] != src:
            cells.append(int(pred[cells[-1]]))
        cells.reverse()
        nx, ny = self.free.shape
        pts = [a] + [self.cell_centre(np.array(divmod(k, ny))) for k in cells[1:-1]] + [b]
        return self._shorten(pts)

    def _shorten(self, pts):
        """Keep a waypoint only where the straight segment from the last kept one is blocked."""
        out = [pts[0]]
        k = 0
        while k < len(pts) - 1:
            m = k + 1
            while m + 1 < len(pts) and self.segment_free(pts[k], pts[m + 1]):
                m += 1
            out.append(pts[m])
            k = m
        return np.array(out)


def route_length(route):
    """Return the length [m] of a polyline (K, 2)."""
    return float(np.linalg.norm(np.diff(route, axis=0), axis=1).sum()) if len(route) > 1 else 0.0
