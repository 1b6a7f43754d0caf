"""What is fitted: each module holds one problem (its unknowns, its linear residual rows,
vector <-> model, residuals, minimal solver and refinement where it has them).

Problems know nothing of the solvers; the algorithms combine the two.
"""
