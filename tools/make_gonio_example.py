"""Write examples/gonio_example.csv: synthetic goniospectral measurements of the Torrance–Sparrow model.

Parameters: α = 1/π, β = 1, γ = 0.15 rad, n = 1.5, S(λ) = reflectfit.gonio.default_reflectance(), 1 %
multiplicative Gaussian noise (seed 0); θi ∈ {0, 15, 30, 45, 60, 70}°, θr = 0…80° every 5°,
φ ∈ {0, 90, 135, 165, 180}°, λ = 400…700 nm every 20 nm. Run: ``.venv/bin/python tools/make_gonio_example.py``
and then ``reflectfit gonio examples/gonio_example.csv --out /tmp/gonio``.
"""

import os
import sys
from pathlib import Path

import numpy as np

import reflectfit  # noqa: F401 - selects the variant and registers the plugin
from reflectfit.gonio import synthesize_measurements, write_measurements


def main(out=None):
    out = Path(out or Path(__file__).resolve().parents[1] / "examples" / "gonio_example.csv")
    meas = synthesize_measurements("torrance_sparrow", alpha=1 / np.pi, beta=1.0, gamma=0.15, n=1.5,
                                   wavelengths=np.arange(400.0, 700.0 + 1e-9, 20.0), noise=0.01, seed=0)
    out.parent.mkdir(parents=True, exist_ok=True)
    write_measurements(out, meas)
    os.chmod(out, 0o644)  # atomic_path's temporary file is private (0600)
    print(f"wrote {out} ({len(meas)} rows)")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else None)
