"""The points stage in torch: batches of networks on ``z = [q, d(q)]`` on CPU or CUDA.

The algorithm of :mod:`.points` (its docstring has the math), on tensors: the limb
chains' poses link by link, the points, the distances into z, the fused networks on z
(:class:`.kernels.TorchKernel`), then the chain rule back to q,

    dGamma_k/dtheta_j = w_j . (M - o_j x F),

with the point forces ``F`` and moments ``M`` summed from each chain's distal end. Blocks
of postures bound the memory: a block's poses are (n, frames, 3, 4).
"""

from __future__ import annotations

import numpy as np

from ..batch_kinematics import skew
from .points import PointsStage

#: postures per block (the poses of a block: ~60 frames x 12 values each)
CPU_BLOCK = 4096
CUDA_BLOCK = 65536


class TorchPointsKernel:
    """``inner`` (a :class:`.kernels.TorchKernel` on z) seen as a kernel on q."""

    def __init__(self, stage: PointsStage, inner) -> None:
        torch = self.torch = inner.torch
        self.stage, self.inner = stage, inner
        dev, dtype = inner.device, inner.t["b"].dtype
        self.block = CUDA_BLOCK if dev.type == "cuda" else CPU_BLOCK

        def tensor(a):
            return torch.as_tensor(np.asarray(a, dtype=np.float64), device=dev, dtype=dtype)

        self.chains = []
        for c in stage.chains:
            k = np.array([skew(a) for a in c.axis])
            self.chains.append({
                "parent": c.parent.tolist(), "index": c.index.tolist(),
                "sign": c.sign.tolist(), "rot": tensor(c.origin[:, :3, :3]),
                "trans": tensor(c.origin[:, :3, 3]), "k": tensor(k), "k2": tensor(k @ k),
                "axis": tensor(c.axis), "eye": tensor(np.eye(3)),
                "link": torch.as_tensor(c.point_link, device=dev),
                "local": tensor(c.point_local)})
        self.outputs = [(o, torch.as_tensor(o.ends, device=dev)) for o in stage.outputs]

    def _closest(self, pa, pb):
        """``(diff, d, s, t)`` of the segments pa[:, :, 0]-pa[:, :, 1] and pb's (n, D, 2,
        3): :func:`sca_gym.link_points.closest_points` on tensors, and the norm."""
        torch = self.torch
        a0, b0 = pa[:, :, 0], pb[:, :, 0]
        u, v, r = pa[:, :, 1] - a0, pb[:, :, 1] - b0, a0 - b0
        a, e = (u * u).sum(-1), (v * v).sum(-1)
        b, c, f = (u * v).sum(-1), (u * r).sum(-1), (v * r).sum(-1)
        tiny, den = 1e-12, a * e - b * b
        zero = torch.zeros_like(a)
        s = torch.where(den > tiny * (a * e).clamp_min(tiny),
                        ((b * f - c * e) / torch.where(den > 0, den, 1.0)).clamp(0, 1), zero)
        sa = (-c / torch.where(a > tiny, a, 1.0)).clamp(0, 1)
        s = torch.where(e > tiny, s, sa)
        s = torch.where(a > tiny, s, zero)
        t = torch.where(e > tiny, (b * s + f) / torch.where(e > tiny, e, 1.0), zero)
        s = torch.where(t < 0, torch.where(a > tiny, sa, zero), torch.where(
            t > 1, torch.where(a > tiny, ((b - c) / torch.where(a > tiny, a, 1.0)).clamp(0, 1),
                               zero), s))
        t = t.clamp(0, 1)
        diff = r + u * s[..., None] - v * t[..., None]
        return diff, diff.norm(dim=-1), s, t

    def _poses(self, c: dict, q):
        """World rotations (n, F, 3, 3) and origins (n, F, 3) of chain ``c``."""
        torch = self.torch
        rots, origins = [], []
        for f, (parent, j, s) in enumerate(zip(c["parent"], c["index"], c["sign"],
                                               strict=True)):
            r, t = c["rot"][f].expand(len(q), 3, 3), c["trans"][f].expand(len(q), 3)
            if parent >= 0:  # base = parent pose @ the fixed origin
                t = torch.einsum("nij,j->ni", rots[parent], c["trans"][f]) + origins[parent]
                r = rots[parent] @ c["rot"][f]
            if j >= 0:  # Rodrigues: I + sin K + (1 - cos) K^2
                theta = s * q[:, j]
                turn = (c["eye"] + torch.sin(theta)[:, None, None] * c["k"][f]
                        + (1.0 - torch.cos(theta))[:, None, None] * c["k2"][f])
                r = r @ turn
            rots.append(r)
            origins.append(t)
        return torch.stack(rots, 1), torch.stack(origins, 1)

    def _torques(self, c: dict, rot, org, pts, force, out) -> None:
        """Add ``w_j . (M - o_j x F)`` of the point forces (n, P, 3) into out (n, J)."""
        torch = self.torch
        n, f_count = len(force), len(c["parent"])
        big_f = torch.zeros((n, f_count, 3), device=force.device, dtype=force.dtype)
        big_m = torch.zeros_like(big_f)
        big_f.index_add_(1, c["link"], force)
        big_m.index_add_(1, c["link"], torch.cross(pts, force, dim=-1))
        for f in range(f_count - 1, -1, -1):
            if c["index"][f] >= 0:
                w = rot[:, f] @ c["axis"][f]
                m = big_m[:, f] - torch.cross(org[:, f], big_f[:, f], dim=-1)
                out[:, c["index"][f]] += c["sign"][f] * (w * m).sum(-1)
            if c["parent"][f] >= 0:
                big_f[:, c["parent"][f]] += big_f[:, f]
                big_m[:, c["parent"][f]] += big_m[:, f]

    def batch(self, q, grad: bool):
        """``q``: a tensor (N, J) on this device, or an array; returns tensors."""
        torch, stage = self.torch, self.stage
        with torch.no_grad():
            q = torch.as_tensor(q, device=self.inner.device, dtype=self.inner.t["b"].dtype)
            if len(q) == 0:
                gamma, gz = self.inner.batch(q.new_zeros((0, stage.size)), grad)
                return gamma, None if gz is None else gz[..., :stage.n_joints]
            gammas, grads = [], []
            for s in range(0, len(q), self.block):
                qs = q[s:s + self.block]
                poses = [self._poses(c, qs) for c in self.chains]
                pts = [torch.einsum("npij,pj->npi", r[:, c["link"]], c["local"])
                       + t[:, c["link"]] for c, (r, t) in zip(self.chains, poses, strict=True)]
                closest = [self._closest(pts[o.a][:, ends[:, :2]], pts[o.b][:, ends[:, 2:]])
                           for o, ends in self.outputs]
                gamma, gz = self.inner.batch(torch.cat([qs, *(c[1] for c in closest)], dim=1),
                                             grad)
                gammas.append(gamma)
                if not grad:
                    continue
                out = gz[..., :stage.n_joints].clone()
                for (o, ends), (diff, r, s_, t_) in zip(self.outputs, closest, strict=True):
                    u = diff / r.clamp_min(1e-12)[..., None]
                    f = gz[:, o.output, o.offset:o.offset + len(o), None] * u
                    for chain, side, sign, w in ((o.a, 0, 1.0, s_), (o.b, 2, -1.0, t_)):
                        c = self.chains[chain]
                        force = torch.zeros((len(qs), len(c["local"]), 3), device=q.device,
                                            dtype=q.dtype)
                        force.index_add_(1, ends[:, side], sign * (1.0 - w[..., None]) * f)
                        force.index_add_(1, ends[:, side + 1], sign * w[..., None] * f)
                        self._torques(c, *poses[chain], pts[chain], force, out[:, o.output])
                grads.append(out)
            return torch.cat(gammas), torch.cat(grads) if grad else None
