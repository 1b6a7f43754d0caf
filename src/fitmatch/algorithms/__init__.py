"""The papers' procedures, written against problems and engines: K-slack, GAP family,
PEARL, EFM, the robust homography pipeline."""
