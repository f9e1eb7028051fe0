"""Reference path: a polyline ``[P, 2]`` with arc length, projection of batched positions, and a goal."""

from __future__ import annotations

from typing import Optional, Sequence, Tuple, Union

import numpy as np
import torch

ArrayLike = Union[np.ndarray, Sequence[Sequence[float]]]


class ReferencePath:
    """A polyline reference path and the goal on it.

    ``points`` [P, 2] (P >= 2; repeated consecutive points are removed), ``goal`` [2] or None for the last
    point. The goal is projected onto the path: ``goal_s`` is its arc length from the first point.
    Torch copies of the segments live on ``device`` for :meth:`project`.
    """

    def __init__(
        self,
        points: ArrayLike,
        goal: Optional[Sequence[float]] = None,
        device: Union[str, torch.device] = "cpu",
        dtype: torch.dtype = torch.float32,
    ) -> None:
        pts = np.asarray(points, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 2:
            raise ValueError("reference path: expected points [P, 2], got shape %s" % (pts.shape,))
        if not np.all(np.isfinite(pts)):
            raise ValueError("reference path: points must be finite")
        keep = np.ones(len(pts), dtype=bool)
        keep[1:] = np.linalg.norm(np.diff(pts, axis=0), axis=1) > 1e-9
        pts = pts[keep]
        if len(pts) < 2:
            raise ValueError("reference path: need at least two distinct points")
        self.points = pts
        self.seg_start = pts[:-1]
        self.seg_vec = np.diff(pts, axis=0)
        self.seg_len = np.linalg.norm(self.seg_vec, axis=1)
        self.seg_s0 = np.concatenate(([0.0], np.cumsum(self.seg_len)[:-1]))
        self.length = float(self.seg_len.sum())
        goal_xy = pts[-1] if goal is None else np.asarray(goal, dtype=float).reshape(2)
        if not np.all(np.isfinite(goal_xy)):
            raise ValueError("reference path: goal must be finite")
        self.goal = goal_xy
        self.goal_s = float(self.project_point(goal_xy)[0])
        self.device = torch.device(device)
        self.dtype = dtype
        self._t_start = torch.as_tensor(self.seg_start, dtype=dtype, device=self.device)
        self._t_vec = torch.as_tensor(self.seg_vec, dtype=dtype, device=self.device)
        self._t_inv_len2 = torch.as_tensor(1.0 / self.seg_len**2, dtype=dtype, device=self.device)
        self._t_len = torch.as_tensor(self.seg_len, dtype=dtype, device=self.device)
        self._t_s0 = torch.as_tensor(self.seg_s0, dtype=dtype, device=self.device)

    @property
    def num_segments(self) -> int:
        return int(self.seg_len.shape[0])

    def _segment_distances(self, xy: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        rel = xy[None, :] - self.seg_start
        tau = np.clip(np.sum(rel * self.seg_vec, axis=1) / self.seg_len**2, 0.0, 1.0)
        foot = self.seg_start + tau[:, None] * self.seg_vec
        return np.linalg.norm(xy[None, :] - foot, axis=1), tau

    def project_point(self, xy: Sequence[float]) -> Tuple[float, float]:
        """Arc length ``s`` [m] of the closest path point to ``xy`` [2] and the distance to it [m]."""
        xy = np.asarray(xy, dtype=float).reshape(2)
        dist, tau = self._segment_distances(xy)
        i = int(np.argmin(dist))
        return float(self.seg_s0[i] + tau[i] * self.seg_len[i]), float(dist[i])

    def remaining(self, xy: Sequence[float]) -> float:
        """Path length [m] from the projection of ``xy`` [2] to the goal (0 past the goal)."""
        return max(self.goal_s - self.project_point(xy)[0], 0.0)

    def segment_window(self, xy: Sequence[float], reach: float) -> torch.Tensor:
        """Indices (long tensor) of the segments within ``reach`` [m] of ``xy`` [2]; the nearest if none."""
        dist, _ = self._segment_distances(np.asarray(xy, dtype=float).reshape(2))
        idx = np.nonzero(dist <= reach)[0]
        if idx.size == 0:
            idx = np.array([int(np.argmin(dist))])
        return torch.as_tensor(idx, dtype=torch.long, device=self.device)

    def project(
        self, positions: torch.Tensor, segments: Optional[torch.Tensor] = None
    ) -> Tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Arc length ``s`` [...], lateral distance [...] and unit path tangent [..., 2] at positions ``[..., 2]``."""
        s, lateral, tx, ty = self.project_xy(positions[..., 0], positions[..., 1], segments)
        tangent = torch.stack(torch.broadcast_tensors(torch.as_tensor(tx, dtype=s.dtype, device=s.device),
                                                      torch.as_tensor(ty, dtype=s.dtype, device=s.device), s)[:2], -1)
        return s, lateral, tangent

    def project_xy(self, x: torch.Tensor, y: torch.Tensor, segments: Optional[torch.Tensor] = None):
        """Projection of points ``(x, y)`` (two tensors of one shape [...]) onto the path.

        Returns ``(s, lateral, tx, ty)``: arc length [m] and distance to the path [m], each [...], and the
        unit tangent of the closest segment (floats for a one-segment window, else [...] tensors).
        ``segments``: indices to consider (:meth:`segment_window`), default all. Cost O(points x segments).
        """
        if segments is None or segments.numel() == self.num_segments:
            start, vec, inv_len2, length, s0 = self._t_start, self._t_vec, self._t_inv_len2, self._t_len, self._t_s0
            index = np.arange(self.num_segments)
        else:
            start, vec = self._t_start[segments], self._t_vec[segments]
            inv_len2, length, s0 = self._t_inv_len2[segments], self._t_len[segments], self._t_s0[segments]
            index = segments.cpu().numpy()
        if start.shape[0] == 1:
            i = int(index[0])
            ax, ay = float(self.seg_start[i, 0]), float(self.seg_start[i, 1])
            vx, vy = float(self.seg_vec[i, 0]), float(self.seg_vec[i, 1])
            seg_len = float(self.seg_len[i])
            rx, ry = x - ax, y - ay
            tau = ((rx * vx + ry * vy) * (1.0 / seg_len**2)).clamp(0.0, 1.0)
            dx, dy = rx - tau * vx, ry - tau * vy
            lateral = (dx * dx + dy * dy).sqrt()
            return float(self.seg_s0[i]) + tau * seg_len, lateral, vx / seg_len, vy / seg_len
        rx = x.unsqueeze(-1) - start[:, 0]  # [..., S]
        ry = y.unsqueeze(-1) - start[:, 1]
        vx, vy = vec[:, 0], vec[:, 1]
        tau = ((rx * vx + ry * vy) * inv_len2).clamp(0.0, 1.0)
        dx, dy = rx - tau * vx, ry - tau * vy
        dist2 = dx * dx + dy * dy
        best = torch.argmin(dist2, dim=-1, keepdim=True)
        s = torch.gather(s0 + tau * length, -1, best).squeeze(-1)
        lateral = torch.gather(dist2, -1, best).squeeze(-1).sqrt()
        best = best.squeeze(-1)
        return s, lateral, (vx / length)[best], (vy / length)[best]
