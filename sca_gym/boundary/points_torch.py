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
        self.outputs = [(o, torch.as_tensor(o.pairs[:, 0], device=dev),
                         torch.as_tensor(o.pairs[:, 1], device=dev)) for o in stage.outputs]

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
                diffs = [pts[o.a][:, ia] - pts[o.b][:, ib] for o, ia, ib in self.outputs]
                dist = [d.norm(dim=-1) for d in diffs]
                gamma, gz = self.inner.batch(torch.cat([qs, *dist], dim=1), grad)
                gammas.append(gamma)
                if not grad:
                    continue
                out = gz[..., :stage.n_joints].clone()
                for (o, ia, ib), d, r in zip(self.outputs, diffs, dist, strict=True):
                    u = d / r.clamp_min(1e-12)[..., None]
                    f = gz[:, o.output, o.offset:o.offset + len(o.pairs), None] * u
                    for chain, index, sign in ((o.a, ia, 1.0), (o.b, ib, -1.0)):
                        c = self.chains[chain]
                        force = torch.zeros((len(qs), len(c["local"]), 3), device=q.device,
                                            dtype=q.dtype)
                        force.index_add_(1, index, sign * f)
                        self._torques(c, *poses[chain], pts[chain], force, out[:, o.output])
                grads.append(out)
            return torch.cat(gammas), torch.cat(grads) if grad else None
