"""Several homographies explaining one set of matches: re-exports of :mod:`fitmatch.models.homography`
(the homography model class) and :mod:`fitmatch.geometry.graph` (the neighbour graph)."""

from fitmatch.geometry.graph import delaunay_edges
from fitmatch.models.homography import (inlier_dlt_refine, minimal_sample_homography, refit_homography,
                                        sample_homographies, symmetric_transfer_error, transfer_cost_matrix)

__all__ = ["transfer_cost_matrix", "inlier_dlt_refine", "delaunay_edges", "sample_homographies",
           "minimal_sample_homography", "refit_homography", "symmetric_transfer_error"]
