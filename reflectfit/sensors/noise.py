"""Sensor noise model for synthetic captures.

A band value v (SPEC §2 units) is converted to electrons with the exposure set by the saturation level:
e = v / v_sat · full_well. Then photon shot noise (Poisson in electrons), Gaussian read noise (σ in electrons),
clipping to [0, full_well] (saturation) and optional quantisation to N bits are applied, and the result is
converted back to band units. Seeded: the same seed gives the same capture.
"""

import numpy as np

__all__ = ["apply_sensor_noise"]


def apply_sensor_noise(image, *, saturation, full_well_e=5000.0, read_noise_e=4.0, bits=None, seed=0,
                       shot_noise=True, clip=True):
    """Simulate the sensor on a noise-free band image.

    Parameters
    ----------
    image : array of shape (H, W, K)
        Noise-free band values v_k (SPEC §2 units), ≥ 0.
    saturation : float
        Band value at which the sensor saturates (maps to ``full_well_e`` electrons).
    full_well_e : float
        Full-well capacity in electrons (sets the shot-noise level: SNR at saturation = √full_well).
    read_noise_e : float
        Standard deviation of the read noise in electrons (0 for none).
    bits : int or None
        Quantise to 2**bits − 1 levels between 0 and saturation; ``None`` for no quantisation.
    seed : int
        Seed of the random generator.

    Returns
    -------
    array of shape (H, W, K), float32, clipped to [0, saturation] when ``clip``.
    """
    v = np.asarray(image, dtype=np.float64)
    if not saturation > 0:
        raise ValueError("saturation must be > 0")
    rng = np.random.default_rng(seed)
    gain = full_well_e / saturation                       # electrons per band unit
    e = np.clip(v, 0.0, None) * gain
    if shot_noise and full_well_e > 0:
        e = rng.poisson(e).astype(np.float64)
    if read_noise_e > 0:
        e = e + rng.normal(0.0, read_noise_e, size=e.shape)
    if clip:
        e = np.clip(e, 0.0, full_well_e)
    if bits:
        levels = 2 ** int(bits) - 1
        e = np.round(e / full_well_e * levels) * (full_well_e / levels)
    return (e / gain).astype(np.float32)
