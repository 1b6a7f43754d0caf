"""The papers' published numbers, transcribed from /work/shared/papers/*.md, for the report.

Each :class:`PaperTable` lists its columns (header, the metric our tasks report, how the
seeds are aggregated) and its rows ``(dataset, method) -> {header: value}``. Values are as
printed in the paper (``1.09E-00`` read as 1.09); a blank cell is absent from the dict.

* ``kslack_table2``: Yu et al. CVPR'11, Table 2 (SfM with known rotations, K = ceil(10% N)).
* ``fm_table1``: Isack & Boykov, Table 1 (Graffiti small/medium/large viewpoint, single model;
  Merton College I, two models, the second model's GQ on the "#2" columns).
* ``fm_table2``: Isack & Boykov, Table 2 (Merton College I, fitting threshold T = 1, 2, 3).

Examples
--------
>>> t = TABLES["kslack_table2"]
>>> t.value("Dino", "K-slack", "RMS"), t.value("Church2", "1-slack", "LP")
(0.42, 590)
>>> TABLES["fm_table1"].value("small viewpoint", "EFM", "TPR")
0.98
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True)
class Column:
    """``header`` as in the paper; ``metric`` the task metric; ``agg`` over seeds: mean, median, var."""

    header: str
    metric: str
    agg: str = "mean"
    fmt: str = ".4g"


@dataclass
class PaperTable:
    key: str
    title: str
    caption: str
    columns: list
    rows: dict = field(default_factory=dict)  # (dataset, method) -> {header: value}

    def value(self, dataset: str, method: str, header: str):
        return self.rows.get((dataset, method), {}).get(header)


def _kslack_table2() -> PaperTable:
    cols = [Column("LP", "n_lp", fmt=".0f"), Column("Removed", "n_removed", fmt=".0f"),
            Column("Removed 3D", "n_removed_points", fmt=".0f"), Column("CPU", "kslack_cpu_s", fmt=".1f"),
            Column("RMS", "rms", fmt=".2f")]
    t = PaperTable("kslack_table2", "K-slack Table 2: SfM with known rotations",
                   "Yu, Eriksson, Chin, Suter (CVPR 2011), Table 2: LPs solved, removed 2D observations "
                   "(removed 3D points), CPU seconds, RMS reprojection error (px); epsilon = 2 px, "
                   "K = ceil(10% N). Dino: 15% of observations perturbed by up to 5 px.", cols)
    data = """
Dino     L1       1   9301  2503  4.8    1.05
Dino     1-slack  234 5861  1437  424.0  0.80
Dino     K-slack  6   6843  1707  21.3   0.42
UWO      L1       1   1566  262   20.9   0.81
UWO      1-slack  25  3593  627   145.6  0.75
UWO      K-slack  2   1565  262   33.7   0.69
House    L1       1   3119  422   34.0   0.82
House    1-slack  21  5790  1166  133.50 0.71
House    K-slack  3   4989  847   62.4   0.70
Church   L1       1   3804  554   40.5   0.90
Church   1-slack  24  8613  2189  213.1  0.73
Church   K-slack  3   6650  1491  85.6   0.76
Church2  L1       1   35651 15440 16.0   1.19
Church2  1-slack  590 18955 6380  3078.1 0.72
Church2  K-slack  6   19622 6200  98.5   0.73
"""
    for line in data.strip().splitlines():
        d, m, lp, rem, rem3, cpu, rms = line.split()
        t.rows[(d, m)] = {"LP": int(lp), "Removed": int(rem), "Removed 3D": int(rem3), "CPU": float(cpu),
                          "RMS": float(rms)}
    return t


_FM_COLS = [Column("GQ median", "gq", "median"), Column("GQ mean", "gq", "mean"), Column("GQ var", "gq", "var"),
            Column("TP", "tp", fmt=".0f"), Column("FP", "fp", fmt=".2f"), Column("TPR", "tpr", fmt=".2f"),
            Column("FPR", "fpr", fmt=".2g")]
_FM_COLS2 = [Column("GQ#2 median", "gq_2", "median"), Column("GQ#2 mean", "gq_2", "mean"),
             Column("GQ#2 var", "gq_2", "var")]


def _fm_rows(t: PaperTable, text: str) -> None:
    """Lines ``block | method | median mean var TP FP TPR FPR [| median2 mean2 var2]``."""
    for line in text.strip().splitlines():
        parts = [p.strip() for p in line.split("|")]
        block, method, vals = parts[0], parts[1], [float(v) for v in parts[2].split()]
        row = dict(zip([c.header for c in _FM_COLS], vals))
        if len(parts) > 3:
            row.update(zip([c.header for c in _FM_COLS2], [float(v) for v in parts[3].split()]))
        t.rows[(block, method)] = row


def _fm_table1() -> PaperTable:
    t = PaperTable("fm_table1", "Fit-&-match Table 1: viewpoint change (Graffiti) and two models (Merton I)",
                   "Isack & Boykov (2014), Table 1: averages over 50 runs of the geometric error ratio GQ "
                   "(median, mean, variance) and ROC attributes (TP, FP, TPR, FPR) of EFM and EF "
                   "(PEARL on SIFT matches at SBR 0.6/0.7/0.8). Multi-model: GQ of the second model on #2.",
                   _FM_COLS + _FM_COLS2)
    _fm_rows(t, """
small viewpoint | EFM | 1.0048 1.0074 4.00E-06 824 18.08 0.98 2.30E-06
small viewpoint | EF SBR=0.6 | 1.0386 1.0475 1.00E-03 602 31.66 0.72 4.10E-06
small viewpoint | EF SBR=0.7 | 1.0415 1.0519 1.30E-03 652 41.14 0.78 5.20E-06
small viewpoint | EF SBR=0.8 | 1.0460 1.0521 8.00E-04 691 51.60 0.82 6.60E-06
medium viewpoint | EFM | 1.0183 1.0194 1.00E-06 501 26.96 0.97 3.10E-06
medium viewpoint | EF SBR=0.6 | 1.1742 1.3031 1.71E-01 94 19.18 0.18 2.20E-06
medium viewpoint | EF SBR=0.7 | 1.1989 1.3012 8.64E-02 171 33.22 0.33 3.80E-06
medium viewpoint | EF SBR=0.8 | 1.0806 1.2594 1.09E-00 256 49.20 0.49 5.6E-06
large viewpoint | EFM | 1.0523 1.0698 2.00E-03 300 15.72 0.96 1.70E-06
large viewpoint | EF SBR=0.6 | 2.6412 2.6413 1.30E-06 9 2 0.03 2.20E-07
large viewpoint | EF SBR=0.7 | 1.8993 2.2440 1.22E-00 19 5.48 0.06 5.90E-07
large viewpoint | EF SBR=0.8 | 2.4915 3.8799 9.31E-00 36 13.04 0.12 1.40E-06
multi-model | EFM | 1.0102 1.0102 1.90E-09 656 36.49 0.98 9.10E-06 | 1.0046 1.0079 1.20E-05
multi-model | EF SBR=0.6 | 1.0625 1.0681 7.00E-04 258 45.48 0.38 1.10E-05 | 1.0397 1.0514 1.80E-03
multi-model | EF SBR=0.7 | 1.0383 1.0420 2.00E-04 344 63.04 0.52 1.60E-05 | 1.0427 1.0630 2.20E-03
multi-model | EF SBR=0.8 | 1.0218 1.0243 3.00E-04 431 76.18 0.64 1.90E-05 | 1.0447 1.0905 9.80E-03
""")
    return t


def _fm_table2() -> PaperTable:
    t = PaperTable("fm_table2", "Fit-&-match Table 2: fitting threshold T (Merton College I)",
                   "Isack & Boykov (2014), Table 2: effect of the fitting threshold T (ground truth, EF and "
                   "EFM) on GQ and ROC attributes, averages over 50 runs; GQ of the second model on #2.",
                   _FM_COLS + _FM_COLS2)
    _fm_rows(t, """
T<=1 | EFM | 1.0031 1.0040 6.3E-6 529 34.20 0.95 8.5E-06 | 1.0225 1.1251 0.0207
T<=1 | EF SBR=0.7 | 1.1999 1.2470 0.0427 241 33.12 0.43 8.3E-06 | 1.2384 1.2750 0.0331
T<=2 | EFM | 1.0102 1.0102 1.9E-9 656 36.489 0.98 9.1E-06 | 1.0046 1.0079 1.2E-5
T<=2 | EF SBR=0.7 | 1.0383 1.0427 0.0002 344 63.04 0.52 1.6E-05 | 1.0427 1.0630 0.0022
T<=3 | EFM | 1.0084 1.0083 0.4E-9 720 45 0.99 1.1E-05 | 1.0046 1.0079 1.2E-5
T<=3 | EF SBR=0.7 | 1.0372 1.0347 2.5E-5 369 65.34 0.51 1.6E-05 | 1.0500 1.0589 0.0015
""")
    return t


TABLES: dict[str, PaperTable] = {t.key: t for t in (_kslack_table2(), _fm_table1(), _fm_table2())}

# The paper figures the grids reproduce (no published numbers to compare: shown as ours only).
FIGURES = {
    "kslack_fig1": "K-slack Fig. 1: line fitting with outliers (L-infinity fit before / after removal)",
    "kslack_fig2": "K-slack Fig. 2: K-slack on synthetic line data",
    "kslack_fig3": "K-slack Fig. 3: effect of K on removed data and fit quality (synthetic)",
    "kslack_fig5": "K-slack Fig. 5: influence of K on CPU time, RMS error and removed matches (homography)",
    "kslack_fig6": "K-slack Fig. 6: mosaics for K = ceil(15% N) versus K = N",
    "kslack_fig8": "K-slack Fig. 8: influence of K on CPU time, RMS error and removed data (SfM)",
    "fm_fig5": "Fit-&-match Fig. 5: ROC of SIFT matches over SBR and EFM results; final energy histograms",
    "fm_fig6": "Fit-&-match Fig. 6: EFM energy over time",
    "fm_fig7": "Fit-&-match Fig. 7: EF versus EFM on Merton College",
    "fm_fig8": "Fit-&-match Fig. 8: EF versus EFM on further image pairs",
}
