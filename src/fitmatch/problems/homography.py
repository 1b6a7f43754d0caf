"""Homography under the max-abs transfer error (13) with cheirality, as LP rows (15)-(16).

``H`` maps ``src`` (image 1) to ``dst`` (image 2) in pixels, OpenCV's convention. The LP
works in Hartley-normalised coordinates ``u = T1 [x, y, 1]``, ``u' = T2 [x', y', 1]`` with
``h33 = 1`` there (8 unknowns). Both transforms are an isotropic scale plus a translation,
so the max-abs error in normalised ``dst`` coordinates is exactly ``s2`` times the error
in pixels: the tolerance becomes ``eps * s2`` and the LP is the pixel problem, exactly.
Per datum, with ``h_j`` the rows of the normalised H and ``(p, q)`` the normalised dst::

    +-(h_1 - p h_3)^T u - eps' h_3^T u <= s_i      (15, x)
    +-(h_2 - q h_3)^T u - eps' h_3^T u <= s_i      (15, y)
    -h_3^T u <= -delta + s_i                       (16, cheirality with a depth margin)

Fixing ``h33 = 1`` in normalised coordinates puts the centroid ``c`` of ``src`` in front
with projective depth ``h_3^T u_c = 1``; ``h_3^T u_i`` is then the depth *ratio*
``lambda_i = (H x_i)_3 / (H c)_3`` (pixel coordinates; invariant to the scale of H): the
distance of ``x_i`` to H's vanishing line over that of the centroid. Cheirality asks every
inlier to lie on the same side of the vanishing line as the centroid.

Why the margin ``delta`` (``min_depth``, default 1e-3) and not the paper's ``-h_3^T u <= s_i``:
at ``h_3^T u_i = 0`` rows (15) force ``h_1^T u_i = h_2^T u_i = 0`` as well, i.e. ``H u_i = 0``:
a *singular* H whose kernel is datum i. Such an LP point has zero slack for datum i although
it maps ``x_i`` nowhere (``residuals`` gives inf), and an LP solution with tiny positive depth
turns the solver's ~1e-9 row accuracy into an unbounded transfer error. On small or
hopeless data (few matches, mostly outliers) the LP optimum sits exactly there, and
:func:`fitmatch.kslack` then failed its final check. With ``lambda_i >= delta`` an LP-feasible
datum has a finite residual within eps, and a row error ``r`` moves it by at most
``r / delta`` normalised units. The margin excludes only models under which an inlier is
over ``1 / delta`` times closer to the vanishing line than the centroid of ``src``. Since
H's local area magnification is ``det(H) / (H x)_3^3``, such a model scales areas at that
inlier ``delta^-3 = 1e9`` times more than at the centroid: a linear scale change of over
3e4 across the matched region, which no feature matcher pairs across. Lower ``min_depth``
for data that really need it.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from fitmatch.errors import InputError
from fitmatch.geometry.homography import apply_homography, hartley_normalize, is_degenerate_sample
from fitmatch.problems.base import ConeRows, LinearResidualProblem, ResidualRows, check_norm, reprojection_error
from fitmatch.validation import as_points, positive_float, same_length

#: Default depth margin ``delta`` of the cheirality row (16) (see the module docstring).
DEFAULT_MIN_DEPTH = 1e-3


class Homography(LinearResidualProblem):
    """K-slack homography problem: eqs. (13)-(16), five LP rows per correspondence.

    Parameters
    ----------
    src, dst : array_like, shape (N, 2)
        Pixel coordinates in image 1 and image 2; ``dst ~ H src``.
    eps : float
        Tolerance on ``max(|x' - x|, |y' - y|)`` in pixels of image 2, > 0.
    min_depth : float, default 1e-3
        Depth margin ``delta`` of the cheirality row (16), in (0, 1): an LP inlier must have
        depth ratio ``(H x_i)_3 / (H c)_3 >= min_depth`` (``c`` the centroid of ``src``; see
        the module docstring for why and for the value).
    norm : {"linf", "l2"}
        "linf" (default): the max-abs error (13), four linear rows. "l2": the Euclidean transfer
        error, one second-order cone ``||((h_1 - p h_3)^T u, (h_2 - q h_3)^T u)|| <= eps' h_3^T u + s_i``
        per datum (:meth:`cone_rows`; :meth:`rows` then holds only the cheirality row (16)).

    Raises
    ------
    InputError
        Non-finite values, wrong shapes, mismatched lengths, fewer than 4 data, all
        ``src`` or all ``dst`` points collinear or coincident, ``eps <= 0``, or
        ``min_depth`` outside (0, 1).

    Examples
    --------
    >>> import numpy as np
    >>> src = np.array([[0., 0.], [100., 0.], [0., 100.], [100., 100.], [50., 20.]])
    >>> prob = Homography(src, src + [5., -3.], eps=1.0)
    >>> prob.n_data, prob.n_vars
    (5, 8)
    >>> H = np.array([[1., 0., 5.], [0., 1., -3.], [0., 0., 1.]])
    >>> bool(np.allclose(prob.residuals(H), 0))
    True
    """

    def __init__(self, src, dst, eps: float, min_depth: float = DEFAULT_MIN_DEPTH, norm: str = "linf"):
        self.norm = check_norm(norm)
        src = as_points(src, "src")
        dst = as_points(dst, "dst")
        same_length(src, dst, "src", "dst")
        self.eps = positive_float(eps, "eps")
        self.min_depth = positive_float(min_depth, "min_depth")
        if not self.min_depth < 1.0:
            raise InputError(f"min_depth must lie in (0, 1) (a depth ratio to the centroid's), got {min_depth!r}")
        if len(src) < 4:
            raise InputError(f"too few data in src/dst: a homography needs at least 4 correspondences, got {len(src)}")
        if is_degenerate_sample(src):
            raise InputError("src is degenerate: all points collinear or coincident, H is not determined")
        if is_degenerate_sample(dst):
            raise InputError("dst is degenerate: all points collinear or coincident, H is not determined")
        self.src = src
        self.dst = dst
        self.n_data = len(src)
        self.n_vars = 8
        # exact (fsum) and centred first: the rows do not depend on the order of the data, and a
        # translation of grid data changes them in no bit
        self.src_n, self.T1 = hartley_normalize(src)
        self.dst_n, self.T2 = hartley_normalize(dst)
        self.eps_n = self.eps * self.T2[0, 0]
        self._centroid = np.r_[src.mean(axis=0), 1.0]

    def rows(self) -> ResidualRows:
        n = self.n_data
        x, y = self.src_n[:, 0], self.src_n[:, 1]
        p, q = self.dst_n[:, 0], self.dst_n[:, 1]
        e = self.eps_n
        z = np.zeros(n)
        one = np.ones(n)
        # columns: h11 h12 h13 h21 h22 h23 h31 h32 ; h33 = 1 moves to the right-hand side
        blocks = [
            (np.c_[x, y, one, z, z, z, -(p + e) * x, -(p + e) * y], p + e),
            (np.c_[-x, -y, -one, z, z, z, (p - e) * x, (p - e) * y], -(p - e)),
            (np.c_[z, z, z, x, y, one, -(q + e) * x, -(q + e) * y], q + e),
            (np.c_[z, z, z, -x, -y, -one, (q - e) * x, (q - e) * y], -(q - e)),
            # (16) -(h31 x + h32 y + 1) <= -delta + s  <=>  -(h31 x + h32 y) - s <= 1 - delta
            (np.c_[z, z, z, z, z, z, -x, -y], (1.0 - self.min_depth) * one),
        ]
        if self.norm == "l2":
            blocks = blocks[4:]        # the cones replace (15)
        r = len(blocks)
        A = np.stack([blk for blk, _ in blocks], axis=1).reshape(r * n, 8)
        b = np.stack([rhs for _, rhs in blocks], axis=1).reshape(r * n)
        owner = np.repeat(np.arange(n, dtype=np.int64), r)
        return ResidualRows(A=sp.csr_matrix(A), b=b, owner=owner)

    def cone_rows(self) -> ConeRows | None:
        """``norm="l2"``: one cone per datum (see the class docstring), in normalised
        coordinates (the Euclidean error scales by ``s2`` exactly as the max-abs one); None for "linf"."""
        if self.norm != "l2":
            return None
        n = self.n_data
        x, y = self.src_n[:, 0], self.src_n[:, 1]
        p, q = self.dst_n[:, 0], self.dst_n[:, 1]
        z, one = np.zeros(n), np.ones(n)
        Fx = np.c_[x, y, one, z, z, z, -p * x, -p * y]
        Fy = np.c_[z, z, z, x, y, one, -q * x, -q * y]
        F = np.stack([Fx, Fy], axis=1).reshape(2 * n, 8)
        h = self.eps_n * np.c_[z, z, z, z, z, z, x, y]
        return ConeRows(F=sp.csr_matrix(F), g=np.stack([-p, -q], axis=1).ravel(),
                        start=2 * np.arange(n + 1, dtype=np.int64), h=sp.csr_matrix(h),
                        k=np.full(n, self.eps_n), owner=np.arange(n, dtype=np.int64), power=1)

    def model_from_vector(self, w: np.ndarray) -> np.ndarray:
        """The pixel homography ``T2^-1 Hn T1`` scaled to ``H[2, 2] == 1``."""
        Hn = np.r_[np.asarray(w, dtype=np.float64), 1.0].reshape(3, 3)
        H = np.linalg.solve(self.T2, Hn @ self.T1)
        if H[2, 2] == 0:
            raise InputError("the homography sends the origin of image 1 to infinity; H[2,2] cannot be 1")
        return H / H[2, 2]

    def vector_residuals(self, w: np.ndarray) -> np.ndarray:
        """:meth:`residuals` of the LP vector ``w``, evaluated in the normalised frame (pixels).

        The same values as ``residuals(model_from_vector(w))`` up to rounding, but exact to
        float64 precision for pixel coordinates far from the origin, where the pixel ``H``
        itself carries a rounding error (at an offset of 1e8 px about 1e-3 px).
        """
        Hn = np.r_[np.asarray(w, dtype=np.float64), 1.0].reshape(3, 3)
        depth = np.c_[self.src_n, np.ones(self.n_data)] @ Hn[2]
        ref = np.r_[self.T1[:2, :2] @ self._centroid[:2] + self.T1[:2, 2], 1.0] @ Hn[2]
        r = np.abs(apply_homography(Hn, self.src_n) - self.dst_n).max(axis=1) / self.T2[0, 0]
        r[~(depth * np.sign(ref) > 0)] = np.inf
        return r

    def residuals(self, model) -> np.ndarray:
        """Transfer error in pixels (max-abs (13), or Euclidean with ``norm="l2"``); ``inf`` where cheirality fails (the point is
        not strictly on the same side of H's vanishing line as the centroid of ``src``).

        The LP rows are stricter by the depth margin: a datum with zero slack has depth
        ratio ``>= min_depth`` and a residual ``<= eps``; a datum with residual ``<= eps``
        and depth ratio ``>= min_depth`` has zero slack (``tests/test_problems_homography.py``).
        """
        H = np.asarray(model, dtype=np.float64)
        if H.shape != (3, 3) or not np.all(np.isfinite(H)):
            raise InputError(f"model must be a finite 3x3 matrix, got shape {H.shape}")
        depth = np.c_[self.src, np.ones(self.n_data)] @ H[2]
        ref = self._centroid @ H[2]
        r = reprojection_error(apply_homography(H, self.src) - self.dst, self.norm)
        r[~(depth * np.sign(ref) > 0)] = np.inf
        return r
