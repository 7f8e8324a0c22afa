"""Copy-on-write map tiles shared by every particle's map (one pool, reference counts)."""

from __future__ import annotations

import numpy as np

TILE = 64
# map channels of a tile: the output log-odds, the matcher's log-odds (weaker misses), the number
# of returns in the cell and the sums of their x and y within it (cell units: the cell mean),
# and the sums of the directions of the beams that hit it (which side the cell was seen from)
LO, MLO, NHIT, SX, SY, SVX, SVY = range(7)
N_CHANNELS = 7  # with sameSide; without it the last two are never written and not kept


class TilePool:
    """Copy-on-write tiles of every particle's map: ``table[p, ty, tx]`` is a slot of ``pool``.

    A tile holds ``channels`` (C) float32 layers of TILE x TILE cells; windows are (P, C, H, W).
    """

    def __init__(self, n: int, channels: int = 1) -> None:
        self.pool = np.zeros((256, channels, TILE, TILE), dtype=np.float32)  # slot 0: the unknown tile
        self.ref = np.zeros(256, dtype=np.int64)
        self.free_slots = list(range(255, 0, -1))
        self.table = np.zeros((n, 0, 0), dtype=np.int64)
        self.tx0 = self.ty0 = 0  # global tile index of table[:, 0, 0]

    def ensure(self, tx_lo: int, ty_lo: int, tx_hi: int, ty_hi: int) -> None:
        """Grow the tile table to cover global tiles [lo, hi)."""
        n, h, w = self.table.shape
        if w and tx_lo >= self.tx0 and ty_lo >= self.ty0 and tx_hi <= self.tx0 + w and ty_hi <= self.ty0 + h:
            return
        pad = 4
        if w:
            nx0, ny0 = min(self.tx0, tx_lo - pad), min(self.ty0, ty_lo - pad)
            nx1, ny1 = max(self.tx0 + w, tx_hi + pad), max(self.ty0 + h, ty_hi + pad)
        else:
            nx0, ny0, nx1, ny1 = tx_lo - pad, ty_lo - pad, tx_hi + pad, ty_hi + pad
        new = np.zeros((n, ny1 - ny0, nx1 - nx0), dtype=np.int64)
        if w:
            new[:, self.ty0 - ny0 : self.ty0 - ny0 + h, self.tx0 - nx0 : self.tx0 - nx0 + w] = self.table
        self.table, self.tx0, self.ty0 = new, nx0, ny0

    def gather(self, tx_lo: int, ty_lo: int, tx_hi: int, ty_hi: int) -> np.ndarray:
        """(P, C, (ty_hi-ty_lo)*TILE, (tx_hi-tx_lo)*TILE) copy of every particle's window."""
        sub = self._sub(tx_lo, ty_lo, tx_hi, ty_hi)
        p, nty, ntx = sub.shape
        c = self.pool.shape[1]
        return self.pool[sub].transpose(0, 3, 1, 4, 2, 5).reshape(p, c, nty * TILE, ntx * TILE)

    def _sub(self, tx_lo: int, ty_lo: int, tx_hi: int, ty_hi: int) -> np.ndarray:
        """(P, nty, ntx) slots of global tiles [lo, hi) (inside the table: see :meth:`ensure`)."""
        return self.table[:, ty_lo - self.ty0 : ty_hi - self.ty0, tx_lo - self.tx0 : tx_hi - self.tx0]

    def positive(self, tx_lo: int, ty_lo: int, tx_hi: int, ty_hi: int, channel: int) -> np.ndarray:
        """(P, H, W) bool window of ``channel > 0``: one channel compared on the tiles, so only a
        byte per cell is rearranged (not every channel's float, as :meth:`gather` does)."""
        return self.compare(tx_lo, ty_lo, tx_hi, ty_hi, channel, (np.greater,))[0]

    def compare(self, tx_lo: int, ty_lo: int, tx_hi: int, ty_hi: int, channel: int,
                ops: tuple[np.ufunc, ...]) -> list[np.ndarray]:
        """(P, H, W) bool windows of ``op(channel, 0)`` for each of ``ops`` (``np.greater``, ...):
        the channel is read from the tiles once; only bytes are rearranged."""
        sub = self._sub(tx_lo, ty_lo, tx_hi, ty_hi)
        p, nty, ntx = sub.shape
        vals = self.pool[sub, channel]
        return [op(vals, 0.0).transpose(0, 1, 3, 2, 4).reshape(p, nty * TILE, ntx * TILE) for op in ops]

    def values(self, pi: np.ndarray, cy: np.ndarray, cx: np.ndarray, channels: slice) -> np.ndarray:
        """(k, C') values of ``channels`` at the global cells (``cx``, ``cy``) of particles ``pi``
        (inside the table)."""
        slots = self.table[pi, cy // TILE - self.ty0, cx // TILE - self.tx0]
        return self.pool[slots, channels, cy % TILE, cx % TILE].reshape(len(pi), -1)

    def own(self, pi: np.ndarray, ty: np.ndarray, tx: np.ndarray) -> None:
        """Make the tiles (``pi``, ``ty``, ``tx``) (table indices, no repeats) private to their
        particle before it writes to them: a shared tile is copied, an unknown one allocated."""
        slots = self.table[pi, ty, tx]
        shared = (slots == 0) | (self.ref[slots] > 1)
        k = int(shared.sum())
        if not k:
            return
        old = slots[shared]
        fresh = self._alloc(k)
        self.pool[fresh] = self.pool[old]  # slot 0 is the all-zero unknown tile
        self.ref[fresh] = 1
        self.table[pi[shared], ty[shared], tx[shared]] = fresh
        old = old[old != 0]
        np.subtract.at(self.ref, old, 1)
        self.free_slots.extend(np.unique(old[self.ref[old] == 0]).tolist())

    def _alloc(self, k: int) -> np.ndarray:
        while len(self.free_slots) < k:
            cap = len(self.pool)
            self.pool = np.concatenate((self.pool, np.zeros_like(self.pool)))
            self.ref = np.concatenate((self.ref, np.zeros(cap, dtype=np.int64)))
            self.free_slots.extend(range(2 * cap - 1, cap - 1, -1))
        out = np.array(self.free_slots[-k:], dtype=np.int64)
        del self.free_slots[-k:]
        return out

    def scatter(self, window: np.ndarray, touched: np.ndarray, tx_lo: int, ty_lo: int) -> None:
        """Write the tiles flagged in ``touched`` (P, nty, ntx) of ``window`` (P, C, H, W) back,
        copying shared ones."""
        pi, tyi, txi = np.nonzero(touched)
        if not len(pi):
            return
        p, c, hh, ww = window.shape
        tiles = window.reshape(p, c, hh // TILE, TILE, ww // TILE, TILE)[pi, :, tyi, :, txi, :]
        ty, tx = tyi + (ty_lo - self.ty0), txi + (tx_lo - self.tx0)
        slots = self.table[pi, ty, tx]
        inplace = (slots != 0) & (self.ref[slots] == 1)
        self.pool[slots[inplace]] = tiles[inplace]
        new_mask = ~inplace
        k = int(new_mask.sum())
        if k:
            old = slots[new_mask]
            fresh = self._alloc(k)
            self.pool[fresh] = tiles[new_mask]
            self.ref[fresh] = 1
            self.table[pi[new_mask], ty[new_mask], tx[new_mask]] = fresh
            old = old[old != 0]
            np.subtract.at(self.ref, old, 1)
            dead = np.unique(old[self.ref[old] == 0])
            self.free_slots.extend(dead.tolist())

    def resample(self, idx: np.ndarray) -> None:
        """Particle i becomes a copy of particle ``idx[i]`` (tiles shared)."""
        self.table = self.table[idx]
        self.ref = np.bincount(self.table.ravel(), minlength=len(self.pool)).astype(np.int64)
        self.ref[0] = 0
        self.free_slots = np.nonzero(self.ref == 0)[0][:0:-1].tolist() if len(self.ref) > 1 else []
        self.free_slots = [s for s in self.free_slots if s != 0]

    def dense(self, p: int, channels: slice = slice(None)) -> tuple[np.ndarray, tuple[float, float]]:
        """Particle ``p``'s whole map (C, H, W) (or only ``channels``), cropped to its known tiles,
        and the cell index of [0, 0]."""
        t = self.table[p]
        c = len(range(self.pool.shape[1])[channels])
        ys, xs = np.nonzero(t)
        if not len(ys):
            return np.zeros((c, TILE, TILE), dtype=np.float32), (0, 0)
        y0, y1, x0, x1 = ys.min(), ys.max() + 1, xs.min(), xs.max() + 1
        sub = t[y0:y1, x0:x1]
        arr = self.pool[sub, channels].transpose(2, 0, 3, 1, 4).reshape(c, (y1 - y0) * TILE, (x1 - x0) * TILE)
        return arr, ((self.tx0 + x0) * TILE, (self.ty0 + y0) * TILE)

    @property
    def tiles_in_use(self) -> int:
        return int(np.count_nonzero(self.ref))


def org_of(tx: int, ty: int, res: float) -> np.ndarray:
    """World position of the lower-left corner of global tile (tx, ty)."""
    return np.array([tx * TILE * res, ty * TILE * res])
