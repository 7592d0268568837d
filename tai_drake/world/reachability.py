"""Inverse reachability of the PR2 arm: where the base may stand for the tool to reach a given pose.

Built once from the closed-form arm's forward kinematics (``arm_ik.ArmChain``): random arm configurations put
the tool somewhere relative to the base; turned around, each says "a base this far from the tool, turned so
relative to its heading, reaches it". The table is keyed by what a base turning on the floor cannot change,
the tool's height above the torso and the direction of gravity in the tool frame (the orientation modulo
yaw), as OpenRAVE's inverse-reachability database and Vahrenkamp et al. (ICRA 2013) do. A query maps the
entries of its cells onto the floor around the target in about a millisecond; every proposal is then solved
exactly by the closed form and checked for collisions by the caller.

The table is a cache: keyed by the bytes of the URDF and this builder's version, built on first use (a few
seconds) in ``model_paths.cache_dir()``, or ahead of time with ``python -m tai_drake.world.reachability``.
"""

from __future__ import annotations

import argparse
import hashlib
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from tai_drake.model_paths import cache_dir, models_root
from tai_drake.world.arm_ik import ArmChain

BUILDER_VERSION = 1


@dataclass(frozen=True)
class ReachabilityConfig:
    """Resolution of the table (the defaults build in seconds and cover the arm's workspace densely)."""

    samples: int = 1_000_000  # random arm configurations
    directions: int = 600  # gravity directions in the tool frame (Fibonacci sphere, ~8 deg apart)
    z_step: float = 0.04  # m: bins of tool height above the torso-lift frame
    xy_step: float = 0.03  # m: base offsets kept once per this cell ...
    yaw_step: float = 0.1  # ... and per this many radians of base heading
    seed: int = 0


@dataclass
class Proposals:
    """Base poses (x, y, yaw) proposed for one tool pose, each with the torso lift it was proposed for and
    the shoulder-pan value of the arm configuration behind it (a seed for the closed form)."""

    bases: np.ndarray  # (K, 3)
    lifts: np.ndarray  # (K,)
    pans: np.ndarray  # (K,)

    def __len__(self) -> int:
        return len(self.bases)


class InverseReachability:
    """The table: per (gravity direction, height) cell, base offsets in the tool's heading frame."""

    def __init__(self, chain_side: str, directions: np.ndarray, z_lo: float, z_step: float, n_z: int,
                 offsets: np.ndarray, cell_start: np.ndarray, config: ReachabilityConfig):
        self.side = chain_side
        self.directions = directions  # (D, 3) unit vectors
        self.z_lo, self.z_step, self.n_z = float(z_lo), float(z_step), int(n_z)
        self.offsets = offsets  # (E, 4) float32: dx, dy, dyaw (in the tool's heading frame), pan
        self.cell_start = cell_start  # (D * n_z + 1,) CSR index into offsets
        self.config = config
        self._tree = cKDTree(directions)

    # -------------------------------------------------------------------------------------- build

    @classmethod
    def build(cls, chain: ArmChain, config: ReachabilityConfig | None = None,
              progress=None) -> InverseReachability:
        cfg = config or ReachabilityConfig()
        rng = np.random.default_rng(cfg.seed)
        directions = fibonacci_sphere(cfg.directions)
        tree = cKDTree(directions)
        lo = np.where(np.isfinite(chain.lower), chain.lower, -np.pi)
        hi = np.where(np.isfinite(chain.upper), chain.upper, np.pi)
        z_lo = -1.2
        n_z = int(np.ceil(2.2 / cfg.z_step))
        keys, values = [], []
        batch = 250_000
        for start in range(0, cfg.samples, batch):
            n = min(batch, cfg.samples - start)
            q = rng.uniform(lo, hi, size=(n, 7))
            X = chain.tool_in_torso(q)
            keep = _outside_body(chain, q)
            X, q = X[keep], q[keep]
            R, p = X[:, :3, :3], X[:, :3, 3]
            g = R[:, 2, :]  # world (torso) z in the tool frame: the rows' z components
            psi = heading(R)
            zi = np.floor((p[:, 2] - z_lo) / cfg.z_step).astype(np.int64)
            ok = (zi >= 0) & (zi < n_z)
            di = tree.query(g[ok])[1]
            cell = di * n_z + zi[ok]
            # base (at the torso frame's floor point) relative to the tool, in the tool's heading frame
            base_xy = -chain.X_FT0[:2, 3]
            c, s = np.cos(psi[ok]), np.sin(psi[ok])
            rel = base_xy[None] - p[ok, :2]
            dx = c * rel[:, 0] + s * rel[:, 1]
            dy = -s * rel[:, 0] + c * rel[:, 1]
            dyaw = _wrap(-psi[ok])
            keys.append(cell)
            values.append(np.stack([dx, dy, dyaw, q[ok, 0]], axis=1))
            if progress is not None:
                progress(start + n, cfg.samples)
        cell = np.concatenate(keys)
        vals = np.concatenate(values)
        # one entry per (cell, quantised offset)
        qx = np.round(vals[:, 0] / cfg.xy_step).astype(np.int64)
        qy = np.round(vals[:, 1] / cfg.xy_step).astype(np.int64)
        qyaw = np.round(vals[:, 2] / cfg.yaw_step).astype(np.int64)
        code = ((cell * 256 + (qx + 128)) * 256 + (qy + 128)) * 128 + (qyaw + 64)
        _, first = np.unique(code, return_index=True)
        cell, vals = cell[first], vals[first]
        order = np.argsort(cell, kind="stable")
        cell, vals = cell[order], vals[order]
        cell_start = np.searchsorted(cell, np.arange(cfg.directions * n_z + 1)).astype(np.int64)
        return cls(chain.side, directions, z_lo, cfg.z_step, n_z, vals.astype(np.float32), cell_start, cfg)

    # -------------------------------------------------------------------------------------- query

    def propose(self, X_WG: np.ndarray, torso_z: np.ndarray, lifts: np.ndarray, *, neighbours: int = 3
                ) -> Proposals:
        """Base poses from which the arm may reach the world tool pose ``X_WG`` (4x4), for each torso lift of
        ``lifts`` (the torso-lift frame then at height ``torso_z`` above the floor, per lift)."""
        R, p = X_WG[:3, :3], X_WG[:3, 3]
        g = R[2, :]
        psi = float(heading(R[None])[0])
        _, dirs = self._tree.query(g, k=neighbours)
        dirs = np.atleast_1d(dirs)
        c, s = np.cos(psi), np.sin(psi)
        out_b, out_l, out_p = [], [], []
        for lift, tz in zip(np.atleast_1d(lifts), np.atleast_1d(torso_z), strict=True):
            z = p[2] - tz
            zf = (z - self.z_lo) / self.z_step
            zi = int(np.floor(zf))
            zs = [zi, zi + 1 if zf - zi >= 0.5 else zi - 1]
            for d in dirs:
                for zk in zs:
                    if not 0 <= zk < self.n_z:
                        continue
                    k = int(d) * self.n_z + zk
                    e = self.offsets[self.cell_start[k]:self.cell_start[k + 1]]
                    if not len(e):
                        continue
                    x = p[0] + c * e[:, 0] - s * e[:, 1]
                    y = p[1] + s * e[:, 0] + c * e[:, 1]
                    out_b.append(np.stack([x, y, _wrap(psi + e[:, 2])], axis=1))
                    out_l.append(np.full(len(e), lift))
                    out_p.append(e[:, 3])
        if not out_b:
            return Proposals(np.zeros((0, 3)), np.zeros(0), np.zeros(0))
        return Proposals(np.concatenate(out_b).astype(float), np.concatenate(out_l), np.concatenate(out_p)
                         .astype(float))

    # -------------------------------------------------------------------------------------- files

    def save(self, path: Path) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(f".{os.getpid()}.tmp.npz")
        cfg = self.config
        np.savez_compressed(tmp, directions=self.directions, offsets=self.offsets, cell_start=self.cell_start,
                            grid=np.array([self.z_lo, self.z_step, self.n_z]), side=np.array(self.side),
                            config=np.array([cfg.samples, cfg.directions, cfg.z_step, cfg.xy_step, cfg.yaw_step,
                                             cfg.seed]))
        os.replace(tmp, path)

    @classmethod
    def load(cls, path: Path) -> InverseReachability:
        with np.load(path) as f:
            z_lo, z_step, n_z = f["grid"]
            c = f["config"]
            cfg = ReachabilityConfig(int(c[0]), int(c[1]), float(c[2]), float(c[3]), float(c[4]), int(c[5]))
            return cls(str(f["side"]), f["directions"], z_lo, z_step, int(n_z), f["offsets"], f["cell_start"], cfg)


def table_key(side: str, config: ReachabilityConfig | None = None) -> str:
    """The cache name of a table: the URDF's bytes, the builder's version and the configuration."""
    cfg = config or ReachabilityConfig()
    h = hashlib.sha256((models_root() / "models" / "pr2" / "pr2.urdf").read_bytes())
    h.update(repr((BUILDER_VERSION, side, cfg)).encode())
    return f"pr2_reachability_{side}-{h.hexdigest()[:16]}.npz"


# tables read in this process, by file: every planning problem (each re-plan's) asks for its arm's table,
# and reading one means decompressing it; a table is never changed once made
_LOADED: dict[Path, InverseReachability] = {}


def load_or_build(chain: ArmChain, config: ReachabilityConfig | None = None, *, log=None) -> InverseReachability:
    """The table of ``chain``'s arm from the cache, built and cached if it is not there (or unreadable); read
    once per process."""
    path = cache_dir() / table_key(chain.side, config)
    if path in _LOADED:
        return _LOADED[path]
    if path.is_file():
        try:
            _LOADED[path] = InverseReachability.load(path)
            return _LOADED[path]
        except (OSError, ValueError, KeyError):
            pass  # a damaged cache file is rebuilt
    t = time.perf_counter()
    table = InverseReachability.build(chain, config)
    try:
        table.save(path)
    except OSError:
        pass  # a read-only cache: the table still serves this process
    if log is not None:
        log(f"built the PR2 inverse-reachability table ({len(table.offsets):,} entries) in "
            f"{time.perf_counter() - t:.1f} s: {path}")
    _LOADED[path] = table
    return table


def heading(R: np.ndarray) -> np.ndarray:
    """Heading (rad) of tool orientations ``R`` (N, 3, 3) about the vertical, consistent with the gravity
    direction: ``heading(Rz(a) R) = heading(R) + a``. Orientation modulo yaw is ``R[:, 2, :]`` (the world's z
    in the tool frame); the heading is that of ``R M(g)^T``, where ``M(g)`` turns the tool frame upright by
    the smallest rotation after a fixed quarter turn about y, so that the one orientation where it is
    undefined is the tool pointing straight up (never a grasp)."""
    R = np.asarray(R, float).reshape(-1, 3, 3)
    g = R[:, 2, :]
    P = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])  # Ry(pi/2)
    v = g @ P.T  # P g
    # minimal rotation taking v to e_z: axis v x e_z = (v_y, -v_x, 0), cos = v_z
    kx, ky = v[:, 1], -v[:, 0]
    cz = v[:, 2]
    f = 1.0 / (1.0 + cz)  # Rodrigues for unit vectors: R = I + K + K^2 / (1 + c)
    Mn = np.zeros((len(R), 3, 3))
    Mn[:, 0, 0] = 1.0 - f * ky * ky
    Mn[:, 0, 1] = f * kx * ky
    Mn[:, 0, 2] = ky
    Mn[:, 1, 0] = f * kx * ky
    Mn[:, 1, 1] = 1.0 - f * kx * kx
    Mn[:, 1, 2] = -kx
    Mn[:, 2, 0] = -ky
    Mn[:, 2, 1] = kx
    Mn[:, 2, 2] = cz
    M = Mn @ P
    Z = R @ np.swapaxes(M, -1, -2)  # = Rz(heading)
    return np.arctan2(Z[:, 1, 0], Z[:, 0, 0])


def fibonacci_sphere(n: int) -> np.ndarray:
    """``n`` nearly evenly spread unit vectors."""
    i = np.arange(n) + 0.5
    z = 1.0 - 2.0 * i / n
    r = np.sqrt(1.0 - z * z)
    phi = np.pi * (3.0 - np.sqrt(5.0)) * i
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


def _outside_body(chain: ArmChain, q: np.ndarray) -> np.ndarray:
    """Arm configurations whose elbow and wrist stay out of the base and torso column (a cheap stand-in
    for a self-collision check: the caller checks every proposal on the real model anyway)."""
    T = chain.torso_in_footprint(np.zeros(1))[0]
    X = chain.tool_in_torso(q)
    wrist = X[:, :3, 3] - chain.a_tool * X[:, :3, 0]
    pts = wrist @ T[:3, :3].T + T[:3, 3]
    inside = (np.abs(pts[:, 0] + 0.0) < 0.36) & (np.abs(pts[:, 1]) < 0.36) & (pts[:, 2] < 0.75)
    torso = (pts[:, 0] > -0.35) & (pts[:, 0] < 0.1) & (np.abs(pts[:, 1]) < 0.2)
    return ~(inside | torso)


def _wrap(a):
    return (np.asarray(a) + np.pi) % (2.0 * np.pi) - np.pi


def main(argv: list[str] | None = None) -> int:
    """``python -m tai_drake.world.reachability``: build (or rebuild) and cache both arms' tables."""
    ap = argparse.ArgumentParser(prog="python -m tai_drake.world.reachability",
                                 description="Build the PR2 inverse-reachability tables into the cache.")
    ap.add_argument("--force", action="store_true", help="rebuild even if a cached table matches")
    args = ap.parse_args(argv)
    from tai_drake.world.arm_ik import chain_from_urdf

    for side in ("r", "l"):
        chain = chain_from_urdf(side)
        path = cache_dir() / table_key(side)
        if path.is_file() and not args.force:
            print(f"{side} arm: cached at {path}")
            continue
        t = time.perf_counter()
        table = InverseReachability.build(chain)
        table.save(path)
        print(f"{side} arm: {len(table.offsets):,} entries in {time.perf_counter() - t:.1f} s -> {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
