"""Gaussian mixtures and Gaussian mixture regression (GMR), the statistics under the motion models.

Time-driven: a mixture is fitted over ``[s | outputs]`` with EM started from equal time slices, and GMR
conditions it on the phase time ``s``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.special import logsumexp
from sklearn.mixture import GaussianMixture


@dataclass(frozen=True, eq=False)
class Mixture:
    """Gaussian mixture parameters: ``weights`` (K,), ``means`` (K, D), ``covariances`` (K, D, D)."""

    weights: np.ndarray
    means: np.ndarray
    covariances: np.ndarray

    @property
    def n_components(self) -> int:
        return len(self.weights)

    def affine(self, A: np.ndarray, b: np.ndarray) -> Mixture:
        """Distribution of ``A x + b``: means mapped, covariances ``A S A^T`` (the re-anchoring map)."""
        return Mixture(self.weights, self.means @ A.T + b, A @ self.covariances @ A.T)

    def log_likelihood(self, X: np.ndarray) -> np.ndarray:
        """``(N,)`` log density of the rows of ``X``."""
        X = np.atleast_2d(np.asarray(X, float))
        return logsumexp(_component_log_pdf(X, self.means, self.covariances) + np.log(self.weights), axis=1)

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        ks = rng.choice(self.n_components, size=n, p=self.weights / self.weights.sum())
        L = np.linalg.cholesky(self.covariances)
        z = rng.standard_normal((n, self.means.shape[1]))
        return self.means[ks] + np.einsum("nij,nj->ni", L[ks], z)

    def to_dict(self) -> dict[str, Any]:
        return {"weights": self.weights.tolist(), "means": self.means.tolist(),
                "covariances": self.covariances.tolist()}

    @staticmethod
    def from_dict(d: Mapping[str, Any]) -> Mixture:
        return Mixture(np.asarray(d["weights"], float), np.asarray(d["means"], float),
                       np.asarray(d["covariances"], float))


def _component_log_pdf(X: np.ndarray, means: np.ndarray, covs: np.ndarray) -> np.ndarray:
    """``(N, K)`` log N(x_n; mu_k, S_k)."""
    L = np.linalg.cholesky(covs)  # (K, D, D)
    diff = X[None, :, :] - means[:, None, :]  # (K, N, D)
    z = np.linalg.solve(L[:, None], diff[..., None])[..., 0]  # (K, N, D)
    logdet = 2.0 * np.log(np.diagonal(L, axis1=1, axis2=2)).sum(axis=1)
    d = X.shape[1]
    return (-0.5 * (np.sum(z * z, axis=2) + logdet[:, None] + d * np.log(2.0 * np.pi))).T


@dataclass(frozen=True, eq=False)
class Regression:
    """GMR result at M inputs: mixture ``mean`` (M, O), ``covariance`` (M, O, O), responsibilities (M, K)."""

    mean: np.ndarray
    covariance: np.ndarray
    responsibilities: np.ndarray
    component_means: np.ndarray  # (M, K, O) conditional means
    component_covariances: np.ndarray  # (K, O, O) conditional covariances (independent of the input)


def gmr(mix: Mixture, x_in: np.ndarray, in_idx: Sequence[int], out_idx: Sequence[int]) -> Regression:
    """Gaussian mixture regression p(x_out | x_in).

    Per component: ``mu_o|i = mu_o + S_oi S_ii^-1 (x - mu_i)``, ``S_o|i = S_oo - S_oi S_ii^-1 S_io``;
    responsibilities ``h_k(x) ~ pi_k N(x; mu_i, S_ii)``; mixture mean ``sum h_k mu_k`` and covariance
    ``sum h_k (S_k + mu_k mu_k^T) - mu mu^T`` (law of total variance).
    """
    i, o = np.asarray(in_idx, int), np.asarray(out_idx, int)
    x = np.asarray(x_in, float).reshape(-1, len(i))
    S = mix.covariances
    S_ii, S_oi, S_oo = S[:, i][:, :, i], S[:, o][:, :, i], S[:, o][:, :, o]
    gain = np.linalg.solve(S_ii, np.swapaxes(S_oi, 1, 2)).swapaxes(1, 2)  # (K, O, I) = S_oi S_ii^-1
    dx = x[:, None, :] - mix.means[None, :, i]  # (M, K, I)
    mu_k = mix.means[None, :, o] + np.einsum("koi,mki->mko", gain, dx)  # (M, K, O)
    cov_k = S_oo - gain @ np.swapaxes(S_oi, 1, 2)  # (K, O, O)
    logp = _component_log_pdf(x, mix.means[:, i], S_ii) + np.log(mix.weights)
    h = np.exp(logp - logsumexp(logp, axis=1, keepdims=True))  # (M, K)
    mean = np.einsum("mk,mko->mo", h, mu_k)
    second = np.einsum("mk,koq->moq", h, cov_k) + np.einsum("mk,mko,mkq->moq", h, mu_k, mu_k)
    cov = second - np.einsum("mo,mq->moq", mean, mean)
    return Regression(mean, 0.5 * (cov + np.swapaxes(cov, 1, 2)), h, mu_k, cov_k)


def fit_time_gmm(X: np.ndarray, n_components: int, *, reg_covar: float, seed: int) -> GaussianMixture:
    """Full-covariance EM initialised from K equal time slices (so component times spread over the phase)."""
    edges = np.linspace(0.0, 1.0, n_components + 1)
    bins = np.clip(np.searchsorted(edges, X[:, 0], side="right") - 1, 0, n_components - 1)
    d = X.shape[1]
    w, mu, prec = np.zeros(n_components), np.zeros((n_components, d)), np.zeros((n_components, d, d))
    for k in range(n_components):
        Xk = X[bins == k]
        if len(Xk) < 2:
            Xk = X
        w[k] = len(Xk)
        mu[k] = Xk.mean(0)
        prec[k] = np.linalg.inv(np.cov(Xk.T, bias=True) + (reg_covar + 1e-4) * np.eye(d))
    gm = GaussianMixture(n_components, covariance_type="full", reg_covar=reg_covar, max_iter=200, tol=1e-4,
                         weights_init=w / w.sum(), means_init=mu, precisions_init=prec, random_state=seed)
    return gm.fit(X)
