"""The paper's kernel baselines (Section IV-B): RBF expansions of Gamma.

Both an SVM and the sparse (budgeted) kernel machine give

    Gamma(x) = sum_i a_i exp(-g |x - c_i|^2) + b,                       (eq. 1)
    dGamma/dx = -2 g sum_i a_i exp(-g |x - c_i|^2) (x - c_i),           (eq. 2)

with ``a_i = alpha_i y_i`` (y = +1 free, -1 collided), so Gamma > 0 is free.

* :func:`train_svm`: the soft-margin SVM (scikit-learn ``SVC``); the ``c_i`` are its
  support vectors. :func:`grid_search_svm` picks C and g coarse to fine, as the paper.
* :func:`train_budgeted`: a *budgeted RBF expansion*, our stand-in for CPSP/SVMperf
  (not on PyPI): at most ``budget`` centres that need not be training points; weights
  by ridge least squares, then centres and weights refined on the SVM's hinge loss and
  L2 penalty by gradient descent. Same functional form and hyper-parameters; a
  different optimiser than CPSP.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np


@dataclass
class RBFExpansion:
    centres: np.ndarray  # (M, dim)
    coef: np.ndarray  # (M,)
    bias: float
    gamma_rbf: float

    @property
    def dim(self) -> int:
        return self.centres.shape[1]

    @property
    def n_parameters(self) -> int:
        return int(self.centres.size + self.coef.size + 2)

    def gamma(self, x: np.ndarray, chunk: int = 4096) -> np.ndarray:
        x = np.asarray(x, dtype=np.float64)
        out = np.empty(len(x))
        c2 = np.einsum("ij,ij->i", self.centres, self.centres)
        for s in range(0, len(x), chunk):
            xs = x[s:s + chunk]
            d2 = np.einsum("ij,ij->i", xs, xs)[:, None] - 2 * xs @ self.centres.T + c2
            out[s:s + chunk] = np.exp(-self.gamma_rbf * np.maximum(d2, 0)) @ self.coef
        return out + self.bias

    def gamma_and_grad(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        x = np.asarray(x, dtype=np.float64)
        diff = x[:, None, :] - self.centres[None]
        k = np.exp(-self.gamma_rbf * np.einsum("nmd,nmd->nm", diff, diff)) * self.coef
        return k.sum(1) + self.bias, -2 * self.gamma_rbf * np.einsum("nm,nmd->nd", k, diff)

    def arrays(self) -> dict[str, np.ndarray]:
        return {"centres": self.centres, "coef": self.coef,
                "bias": np.array(self.bias), "gamma_rbf": np.array(self.gamma_rbf)}

    @classmethod
    def from_arrays(cls, a: dict) -> RBFExpansion:
        return cls(np.asarray(a["centres"], float), np.asarray(a["coef"], float),
                   float(a["bias"]), float(a["gamma_rbf"]))


def fit_kernel(method: str, x: np.ndarray, collided: np.ndarray, c: float, g: float,
               seed: int = 0) -> tuple[RBFExpansion, dict]:
    """Train the kernel baseline ``method`` ("svm" or "sparse-svm") with C and g."""
    if method == "svm":
        return train_svm(x, collided, c, g)
    if method == "sparse-svm":
        return train_budgeted(x, collided, c, g, seed=seed)
    raise ValueError(f"unknown kernel method {method!r}; use svm or sparse-svm")


def _labels(collided: np.ndarray) -> np.ndarray:
    return np.where(np.asarray(collided, dtype=bool), -1, 1)


def train_svm(x: np.ndarray, collided: np.ndarray, c: float, g: float) -> tuple[RBFExpansion, dict]:
    """Soft-margin RBF SVM; returns the expansion over its support vectors."""
    from sklearn.svm import SVC

    t = time.perf_counter()
    svc = SVC(C=c, kernel="rbf", gamma=g, cache_size=2000).fit(x, _labels(collided))
    sign = 1.0 if svc.classes_[1] == 1 else -1.0  # decision > 0 means classes_[1]
    model = RBFExpansion(svc.support_vectors_.copy(), sign * svc.dual_coef_[0].copy(),
                         sign * float(svc.intercept_[0]), g)
    return model, {"seconds": time.perf_counter() - t, "n_sv": int(len(svc.support_))}


def grid_search_svm(x: np.ndarray, collided: np.ndarray, seed: int = 0, fit_size: int = 5000,
                    val_size: int = 5000) -> dict:
    """Coarse-to-fine search of C in [1, 5000] and g in [0.1, 10] (paper: two 5x5 grids,
    then a finer one), on subsets; returns the best ``{"C", "gamma", "val_accuracy",
    "grid"}``."""
    rng = np.random.default_rng(seed)
    idx = rng.permutation(len(x))
    fit_size = min(fit_size, len(x) // 2)
    fit, val = idx[:fit_size], idx[fit_size:fit_size + val_size]
    tried = []

    def score(c: float, g: float) -> float:
        model, _ = train_svm(x[fit], collided[fit], c, g)
        acc = float(np.mean((model.gamma(x[val]) < 0) == collided[val]))
        tried.append({"C": c, "gamma": g, "val_accuracy": acc})
        return acc

    cs, gs = np.geomspace(1, 5000, 5), np.geomspace(0.1, 10, 5)
    for _ in range(2):  # two 5x5 grids, the second one around the best of the first
        best = max((score(c, g), c, g) for c in cs for g in gs)
        _, c0, g0 = best
        cs = np.clip(c0 * np.geomspace(1 / 4, 4, 5), 1, 5000)
        gs = np.clip(g0 * np.geomspace(1 / 2.5, 2.5, 5), 0.1, 10)
    acc, c, g = max((t["val_accuracy"], t["C"], t["gamma"]) for t in tried)
    return {"C": float(c), "gamma": float(g), "val_accuracy": acc, "grid": tried}


def train_budgeted(x: np.ndarray, collided: np.ndarray, c: float, g: float,
                   budget: int = 1000, seed: int = 0, steps: int = 600,
                   batch_size: int = 4096, lr: float = 3e-3,
                   chunk: int = 8192) -> tuple[RBFExpansion, dict]:
    """Budgeted RBF expansion of at most ``budget`` centres, in two stages.

    1. Centres: training points, half from each class. Weights and bias: ridge least
       squares on the labels y = +-1 over all rows,
       ``min_a,b sum (K a + b - y)^2 + |a|^2 / (2 C)`` (the SVM's C as the penalty),
       accumulated chunk by chunk, so every row counts at M x M memory.
    2. Centres, weights and bias refined on the SVM's objective,
       ``0.5 |a|^2 / n + C mean(hinge(y Gamma(x)))``, with Adam on minibatches and a
       cosine schedule (centres may leave the data: the CPSP property).

    Stage 1 is what makes it work: on submodel 1 (270k rows, C = 2500, g = 0.5) Adam
    alone from the same start reached 0.70 test accuracy, least squares 0.78, refined
    0.78."""
    import torch

    t0 = time.perf_counter()
    rng = np.random.default_rng(seed)
    y = _labels(collided).astype(np.float64)
    pos, neg = np.flatnonzero(y > 0), np.flatnonzero(y < 0)
    m = min(budget, len(x))
    start = np.concatenate([rng.choice(pos, min(len(pos), m // 2), replace=False),
                            rng.choice(neg, min(len(neg), m - m // 2), replace=False)])
    centres = np.asarray(x[start], dtype=np.float64)
    m = len(centres)
    gram, rhs = np.zeros((m + 1, m + 1)), np.zeros(m + 1)
    c2 = np.einsum("ij,ij->i", centres, centres)
    for s in range(0, len(x), chunk):
        xs = np.asarray(x[s:s + chunk], dtype=np.float64)
        d2 = np.einsum("ij,ij->i", xs, xs)[:, None] - 2 * xs @ centres.T + c2
        k = np.hstack([np.exp(-g * np.maximum(d2, 0)), np.ones((len(xs), 1))])
        gram += k.T @ k
        rhs += k.T @ y[s:s + chunk]
    gram[np.arange(m), np.arange(m)] += 1.0 / (2.0 * c)  # the bias is not penalised
    sol = np.linalg.solve(gram, rhs)

    torch.manual_seed(seed)
    ct = torch.tensor(centres, dtype=torch.float32, requires_grad=True)
    coef = torch.tensor(sol[:m], dtype=torch.float32, requires_grad=True)
    bias = torch.tensor(float(sol[m]), dtype=torch.float32, requires_grad=True)
    xt = torch.as_tensor(np.asarray(x, dtype=np.float32))
    yt = torch.as_tensor(y, dtype=torch.float32)
    opt = torch.optim.Adam([ct, coef, bias], lr=lr)
    schedule = torch.optim.lr_scheduler.CosineAnnealingLR(opt, max(steps, 1))
    gen = torch.Generator().manual_seed(seed)
    for _ in range(steps):
        idx = torch.randint(len(xt), (min(batch_size, len(xt)),), generator=gen)
        k = torch.exp(-g * torch.cdist(xt[idx], ct).square())
        margin = yt[idx] * (k @ coef + bias)
        loss = 0.5 * coef.square().sum() / len(xt) + c * torch.relu(1 - margin).mean()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        schedule.step()
    model = RBFExpansion(ct.detach().double().numpy(), coef.detach().double().numpy(),
                         float(bias.detach()), g)
    return model, {"seconds": time.perf_counter() - t0, "n_sv": m}
