"""A 2-D pose graph of SLAM keyframes, optimised by GTSAM (Levenberg-Marquardt on ``Pose2``).

Nodes are keyframe poses (x, y, yaw) in the map frame; edges are relative poses measured between two keyframes
(``BetweenFactorPose2``: the pose of j in the frame of i) with an information matrix in the body frame of j, the
tangent space GTSAM's ``Pose2`` error lives in. The first node is held by a tight prior (the map frame is where
the first keyframe is). Loop-closure edges can get a Cauchy kernel (``robust_scale`` > 0), so that one wrong
closure pulls less than it would as a plain Gaussian.
"""

from __future__ import annotations

import numpy as np

from perception.errors import PerceptionError


class PoseGraphError(PerceptionError):
    """Bad pose-graph input (an edge to an unknown node, an information matrix that is not 3 x 3 SPD)."""


def _gtsam():
    import gtsam  # BSD; imported on first use (the SLAM without loop closure does not need it)

    return gtsam


class PoseGraph:
    """Keyframe poses and the relative-pose constraints between them."""

    def __init__(self, anchor_sigma: float = 1e-4, robust_scale: float = 0.0):
        """``anchor_sigma``: standard deviation (m, rad) of the prior on the first node; ``robust_scale``: the
        Cauchy kernel's scale on loop edges, in standard deviations of their noise (0: no kernel)."""
        self.anchor_sigma = float(anchor_sigma)
        self.robust_scale = float(robust_scale)
        self.n_nodes = 0
        self.edges: list[tuple[int, int, np.ndarray, np.ndarray, bool]] = []

    def add_node(self) -> int:
        self.n_nodes += 1
        return self.n_nodes - 1

    def add_edge(self, i: int, j: int, relative, information, loop: bool = False) -> None:
        """The pose of node ``j`` in the frame of node ``i`` is ``relative`` (x, y, yaw), with ``information``
        (3 x 3, in the frame of j); ``loop``: a loop closure (robust kernel)."""
        if not (0 <= i < self.n_nodes and 0 <= j < self.n_nodes) or i == j:
            raise PoseGraphError(f"edge {i} -> {j}: nodes must be distinct and in [0, {self.n_nodes})")
        info = np.asarray(information, dtype=np.float64)
        if info.shape != (3, 3) or not np.all(np.isfinite(info)) or np.linalg.eigvalsh(info).min() <= 0:
            raise PoseGraphError(
                f"edge {i} -> {j}: information must be a finite 3 x 3 SPD matrix, got {info}"
            )
        self.edges.append((i, j, np.asarray(relative, dtype=np.float64).copy(), info.copy(), bool(loop)))

    @property
    def n_loops(self) -> int:
        return sum(1 for e in self.edges if e[4])

    def _factors(self):
        gtsam = _gtsam()
        graph = gtsam.NonlinearFactorGraph()
        sig = np.full(3, self.anchor_sigma)
        graph.add(
            gtsam.PriorFactorPose2(0, gtsam.Pose2(0.0, 0.0, 0.0), gtsam.noiseModel.Diagonal.Sigmas(sig))
        )
        kernel = (
            gtsam.noiseModel.mEstimator.Cauchy.Create(self.robust_scale) if self.robust_scale > 0 else None
        )
        for i, j, rel, info, loop in self.edges:
            noise = gtsam.noiseModel.Gaussian.Information(info)
            if loop and kernel is not None:
                noise = gtsam.noiseModel.Robust.Create(kernel, noise)
            graph.add(gtsam.BetweenFactorPose2(i, j, gtsam.Pose2(*rel), noise))
        return graph

    def optimise(self, poses: np.ndarray, max_iterations: int = 50) -> np.ndarray:
        """The optimised poses (N x 3), starting from ``poses`` (N x 3, the current estimates, node 0 first).
        The prior holds node 0 where ``poses[0]`` is."""
        gtsam = _gtsam()
        poses = np.asarray(poses, dtype=np.float64)
        if poses.shape != (self.n_nodes, 3):
            raise PoseGraphError(f"optimise: {self.n_nodes} poses (N x 3) expected, got {poses.shape}")
        # work in the frame of node 0, so that its prior is the identity
        T0 = gtsam.Pose2(*poses[0])
        values = gtsam.Values()
        for k, p in enumerate(poses):
            values.insert(k, T0.between(gtsam.Pose2(*p)))
        params = gtsam.LevenbergMarquardtParams()
        params.setMaxIterations(max_iterations)
        result = gtsam.LevenbergMarquardtOptimizer(self._factors(), values, params).optimize()
        out = np.empty_like(poses)
        for k in range(self.n_nodes):
            q = T0.compose(result.atPose2(k))
            out[k] = (q.x(), q.y(), q.theta())
        return out

    def error(self, poses: np.ndarray) -> float:
        """The graph's total error (half the sum of squared whitened residuals, kernels applied) at ``poses``."""
        gtsam = _gtsam()
        poses = np.asarray(poses, dtype=np.float64)
        T0 = gtsam.Pose2(*poses[0])
        values = gtsam.Values()
        for k, p in enumerate(poses):
            values.insert(k, T0.between(gtsam.Pose2(*p)))
        return float(self._factors().error(values))
