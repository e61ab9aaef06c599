"""Write the camera CSV files under scenes/cameras/ (run from the repository root):

* default_six_band.csv — the built-in camera (reflectfit.sensors.default_camera: model CCD QE × six Gaussian
  filters, FWHM 60 nm, centres 420…665 nm);
* alt_six_band.csv — a different six-band camera for tests and trials: the same model CCD behind six narrower
  filters (FWHM 45 nm, peak 0.8) centred at 430, 475, 525, 575, 625, 680 nm, band names C1…C6.
"""

import numpy as np

from reflectfit.sensors import Camera, ccd_quantum_efficiency, default_camera


def alt_camera():
    wl = np.arange(380.0, 780.0 + 1e-9, 5.0)
    qe = ccd_quantum_efficiency(wl)
    s = 45.0 / (2.0 * np.sqrt(2.0 * np.log(2.0)))
    centres = (430.0, 475.0, 525.0, 575.0, 625.0, 680.0)
    sens = np.array([qe * 0.8 * np.exp(-0.5 * ((wl - c) / s) ** 2) for c in centres])
    return Camera(wl, sens, [f"C{i + 1}" for i in range(6)], name="alternative six-band camera")


if __name__ == "__main__":
    default_camera().to_csv("scenes/cameras/default_six_band.csv")
    alt_camera().to_csv("scenes/cameras/alt_six_band.csv")
    print("wrote scenes/cameras/default_six_band.csv and scenes/cameras/alt_six_band.csv")
