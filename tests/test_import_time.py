"""`import fitmatch` and the public names that do not need them load no OpenCV, matplotlib, Dask, h5py or pandas."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

HEAVY = ("cv2", "matplotlib", "dask", "distributed", "h5py", "pandas")
SRC = str(Path(__file__).resolve().parents[1] / "src")


def _loaded_after(code: str) -> list[str]:
    probe = (f"import sys\n{code}\nimport json\n"
             f"print(json.dumps(sorted({{m.split('.')[0] for m in sys.modules}} & set({HEAVY!r}))))")
    p = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=300,
                       env={"PYTHONPATH": SRC, "PATH": "/usr/bin:/bin"})
    assert p.returncode == 0, p.stderr
    return json.loads(p.stdout.strip().splitlines()[-1])


def test_import_fitmatch_is_light():
    assert _loaded_after("import fitmatch") == []


def test_public_names_and_modules_are_light():
    import fitmatch

    names = [n for n in fitmatch.__all__ if n != "__version__"]
    code = "import fitmatch\n" + "\n".join(f"fitmatch.{n}" for n in names) + \
        "\nimport fitmatch.io, fitmatch.results, fitmatch.cli\nfitmatch.cli.main.list_commands(None)"
    assert _loaded_after(code) == []


def test_a_fit_loads_no_plotting_or_dask():
    code = ("import numpy as np, fitmatch\nx = np.linspace(0, 1, 30); y = 2 * x\n"
            "fitmatch.kslack(fitmatch.LineFit(x, y, 0.01)).to_dict()")
    assert _loaded_after(code) == []
