"""Noise floor of issue 7's 2 %-noise targets: how well can *any* estimator recover white points and spectra
from six noisy band values of the benchmark's populations?

The benchmark (``bench_generalisation.py``) adds independent Gaussian noise of 2 % of each band value
(``s_k = a_k (1 + 0.02 ε_k)``, ``a = A E``) and scores white-point ΔE00, spectral angle and smoothed angle of
lamps, and body-colour ΔE00 under D65 of reflectances estimated from ``b = A (E S)``.  Here three reference
estimators and an oracle are fitted for each population, camera and noise level, and scored on the benchmark's
own draws (the same spectra, the same noise draws for seed 0, and further noise seeds):

* **linear** — the linear minimum-mean-square-error (Wiener) estimator of the scored quantity from the noisy band
  values, for the population: ``t̂ = W s`` with ``W = (Σ t aᵀ)(Σ a aᵀ + σ² diag Σ a²)⁻¹`` over a training sample
  (exact second moments of the multiplicative noise, no noise draws).  The target ``t`` is the white point's XYZ
  (normalised to Y = 1) for the white-point score, the spectrum normalised over 400–700 nm for the angles, and
  the reflectance itself for the body colour.  No intercept: scale-equivariant, as the lamp's intensity is unknown.
* **Bayes** — the posterior mean under the population's own distribution, by importance weighting of a large
  training sample drawn from the benchmark's generators (another seed): weights ``exp(−‖P (log s − log a_i)‖² /
  2σ²)`` with ``P`` the centring projection (the unknown intensity ``log c`` marginalised under a flat prior; the
  log-normal approximation of the 2 % noise, exact to O(σ²)).  The white point is the posterior mean of CIELAB
  (the white point's Lab as :func:`reflectfit.spectral.common.white_point_delta_e00` computes it), the spectrum
  the posterior mean of the 400–700 nm-normalised spectra (the direction that maximises the expected cosine),
  a reflectance the posterior mean of the training reflectances scaled to the band values.  With an unlimited
  sample this is the Bayes estimator (squared error in Lab / expected cosine); with a finite one it is starved
  where the posterior is narrow compared with the sample's spacing: ``ESS`` is its median effective sample size.
* **local linear** — a nonparametric regression of the same targets on the centred log band values of the
  training spectra *with the benchmark's noise drawn on them*, fitted over the k nearest training points of each
  query (tricube weights, k from (100, 300, 1000, 3000) chosen on validation draws).  It estimates the same
  posterior mean E[t | s] without the likelihood and needs far fewer samples than the importance weights (the
  local linear term removes the window's first-order bias).  ``local linear N/4``: the same on a quarter of the
  training sample — where the two agree, the estimate has stopped improving with the sample.
* **oracle fit** — not an estimator: the truth moved by the least-curvature correction that reproduces the noisy
  band values exactly.  The error of a method that knew the spectrum's shape and honoured the data exactly.

Every estimator's error is an upper bound of the floor (the Bayes risk): no estimator can do better than the
best one for the population, and each of these is one estimator.  The local linear and Bayes estimates approach
the floor as the sample grows; "floor" in the tables below means the best of them, with that caveat.

Noise-free rows (the *noise-free part*: what six bands cannot see, without noise): the same estimators at σ = 0;
the Bayes kernel then needs a bandwidth, chosen per camera from (0.002, 0.005, 0.01, 0.02) on held-in
validation draws of another seed (criterion: mean white ΔE00 for lamps, mean ΔE00 D65 for reflectances) — it is
an upper bound of the noise-free floor, limited by the sample's density (the local linear estimate gets its k
likewise).

Populations:

* ``synthetic smooth``, ``synthetic LED``, ``synthetic`` reflectances: the benchmark's generators
  (``synthetic_spectra``), training seed :data:`TRAIN_SEED` (+1, +2), validation seed :data:`VALIDATION_SEED`.
  These are floors in the proper sense: the prior is the population's own.
* ``measured LOO`` (and its ``smooth measured`` subset): the other measured lamps, each lamp with every lamp
  within 3° of it removed from the training set, as the benchmark holds them out (noise-free Bayes bandwidth:
  the project's model floor, 0.002; no local linear estimate, as ~400 lamps leave no held-in data to choose k
  on).  The prior is ~400 lamps, not the population: a reference, not a floor.  The smooth measured lamps are
  also estimated with the synthetic smooth lamps' prior (``smooth measured, synthetic-smooth prior``; its
  settings chosen on that generator's validation draws): a reference for lamps of that kind.
* reflectances ``Munsell``, ``TM-30 R4880``, ``ColorChecker``, ``CIE TCS + CQS VS``: the basis's training
  spectra (without the set's own for Munsell and TM-30, as in the benchmark) as an empirical prior: a reference
  (bandwidth and k chosen on 200 spectra held out of that training set).
  Every reflectance's lamp (D65, A, FL11, LED-B3 in turn) is known exactly here, where the benchmark estimates it:
  more information, so a lower error than any estimator of the benchmark could reach with the same prior.

The "ours" column is read from the full run recorded at the top of benchmarks/RESULTS_generalisation.md
(:func:`ours_from_results`): rerun ``bench_generalisation.py`` first when the estimator has changed.

Usage::

    PYTHONPATH=. python benchmarks/noise_floor.py [--quick] [--seeds N] [--train N] [--only lamps] > table.md

``--quick``: the benchmark's quick subsets, training samples of 15 000, two noise seeds (a few minutes).
"""

import argparse
import os
import sys
import time
from pathlib import Path

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

import bench_generalisation as bg  # noqa: E402
from synthetic_spectra import phosphor_leds, smooth_lamps, smooth_reflectances  # noqa: E402

from reflectfit.colorimetry import XYZ_on_grid  # noqa: E402
from reflectfit.spectra import GRID_NM, named_illuminant  # noqa: E402
from reflectfit.spectral import common as sc  # noqa: E402

VIS = sc.VISIBLE
#: Training draws of the synthetic generators (the benchmark draws with 1, 2, 3; the settings' tools with 1000).
TRAIN_SEED = 5000
#: Held-in validation draws for the noise-free bandwidth.
VALIDATION_SEED = 6000
#: Relative band noise of the noisy rows: the benchmark's 2 % (``--noise`` asks the same question at another
#: level; "ours" is then not shown, as the benchmark ran at 2 % only).
NOISE = 0.02
#: Noise-free Bayes bandwidths tried (log band units); the choice is made on validation draws.
BANDWIDTHS = (0.002, 0.005, 0.01, 0.02)

#: Where our estimator's numbers are read (:func:`ours_from_results`): the benchmark's recorded full run.
RESULTS = Path(__file__).resolve().parent / "RESULTS_generalisation.md"
CAMERA_ORDER = ("default", "alt", "shifted")


def _cell(text):
    """'1.24 / 2.36' → (1.24, 2.36); '—' or anything else → None."""
    parts = [p.strip() for p in text.split("/")]
    try:
        return tuple(float(p) for p in parts) if len(parts) == 2 else None
    except ValueError:
        return None


def ours_from_results(path=RESULTS):
    """Our estimator's median / 90th numbers from the full run recorded at the top of ``path``
    (benchmarks/RESULTS_generalisation.md): its "Illuminants" and "Reflectances" tables and, for all reflectance
    sets together, the targets table. Returns {(set, noise): {metric: ((median, 90th) per camera of
    :data:`CAMERA_ORDER`)}} (median ``None`` where only the 90th is recorded); {} when the file is missing."""
    try:
        lines = Path(path).read_text().splitlines()
    except OSError:
        return {}
    out = {}
    section = None
    for line in lines:
        if line.startswith("## "):
            if section in ("Illuminants", "Reflectances") and line[3:].split()[0] not in ("Illuminants",
                                                                                        "Reflectances"):
                break                                  # the full run's tables end where another section begins
            section = line[3:].split()[0]
            continue
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if section == "Targets" and cells[0].startswith("reflectances (all sets): ΔE00 D65 90th"):
            noise = 0.02 if "2 % noise" in cells[0] else 0.0
            values = [float(v) for v in cells[2].split("/")]
            out[("reflectances (all sets)", noise)] = {"d65": tuple((None, v) for v in values)}
        elif section in ("Illuminants", "Reflectances") and len(cells) > 6 and cells[1] in CAMERA_ORDER \
                and cells[2] in ("0%", "2%"):
            noise = 0.02 if cells[2] == "2%" else 0.0
            metrics = {"angle": cells[4], "smoothed": cells[5], "white": cells[6]} if section == "Illuminants" \
                else {"d65": cells[5]}
            entry = out.setdefault((cells[0], noise), {})
            for metric, text in metrics.items():
                per_cam = list(entry.get(metric, (None,) * len(CAMERA_ORDER)))
                per_cam[CAMERA_ORDER.index(cells[1])] = _cell(text)
                entry[metric] = tuple(per_cam)
    return out


#: The smooth measured lamps estimated with the synthetic smooth lamps' prior (a reference: they were not drawn
#: from it).
SMOOTH_PRIOR = "smooth measured, synthetic-smooth prior"

#: Issue 7's targets (noise-free value; "at most twice" with 2 % noise): (population, metric, statistic) -> limit.
TARGETS = {("synthetic smooth", "angle", 50): 0.5, ("synthetic smooth", "angle", 90): 1.5,
           ("synthetic smooth", "white", 90): 0.5,
           ("smooth measured", "angle", 50): 0.5, ("smooth measured", "angle", 90): 1.5,
           ("smooth measured", "white", 90): 0.5,
           ("measured LOO", "white", 50): 0.3, ("measured LOO", "white", 90): 1.0,
           ("measured LOO", "smoothed", 90): 3.0,
           ("synthetic LED", "white", 90): 0.7, ("synthetic LED", "smoothed", 90): 2.0,
           ("reflectances (all sets)", "d65", 90): 0.8}


# ------------------------------------------------------------------------------------------------------------
# scored quantities and metrics (the benchmark's, vectorised)

def white_lab(xyz):
    """CIELAB of white points from XYZ of shape (N, 3): normalised to Y = 1, ``colour.XYZ_to_Lab`` with its default
    reference white, as :func:`reflectfit.spectral.common.white_point_delta_e00`."""
    import colour

    xyz = np.atleast_2d(np.asarray(xyz, float))
    return np.asarray(colour.XYZ_to_Lab(xyz / xyz[:, 1:2]), float)


def delta_e00(lab1, lab2):
    import colour

    return np.asarray(colour.delta_E(lab1, lab2, method="CIE 2000"), float)


def unit_visible(E):
    """Spectra of shape (N, W) divided by their 400–700 nm norm."""
    E = np.atleast_2d(np.asarray(E, float))
    return E / np.linalg.norm(E[:, VIS], axis=1, keepdims=True)


def angles_deg(est, truth, sigma_nm=None):
    """Row-wise :func:`sc.spectral_angle_deg` (400–700 nm), after :func:`sc.gaussian_smooth` when ``sigma_nm``."""
    if sigma_nm is not None:
        est, truth = sc.gaussian_smooth(est, sigma_nm), sc.gaussian_smooth(truth, sigma_nm)
    a, b = np.atleast_2d(est)[:, VIS], np.atleast_2d(truth)[:, VIS]
    c = np.sum(a * b, axis=1) / (np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1))
    return np.degrees(np.arccos(np.clip(c, -1.0, 1.0)))


def noisy_bands(a, noise, seeds):
    """The benchmark's noise model (``bench_generalisation._noisy``) on rows of ``a`` (N, K), one seed per row."""
    return np.array([np.maximum(bg._noisy(v, noise, np.random.default_rng(s)), 1e-12) for v, s in zip(a, seeds)])


# ------------------------------------------------------------------------------------------------------------
# the two estimators

def lmmse(targets, a, noise, ridge=1e-10):
    """Linear MMSE map ``W`` (P, K) from ``s = a ∘ (1 + noise ε)`` to ``targets`` over training pairs.

    Parameters
    ----------
    targets : array of shape (N, P)
    a : array of shape (N, K)
        Noise-free band values of the training spectra (same per-pair scale as ``targets``).
    noise : float
        Relative standard deviation of each band value (0 for least squares).
    """
    Rss = a.T @ a + noise ** 2 * np.diag(np.sum(a ** 2, axis=0))
    Rss += ridge * np.trace(Rss) / Rss.shape[0] * np.eye(Rss.shape[0])
    return np.linalg.solve(Rss, (targets.T @ a).T).T


def _centred_log(v):
    lv = np.log(np.maximum(v, 1e-300))
    return lv - lv.mean(axis=1, keepdims=True)


def posterior(s, a, sigma, *, chunk=64):
    """Importance weights of training spectra given noisy band values.

    Parameters
    ----------
    s : array of shape (M, K)
        Observed band values.
    a : array of shape (N, K)
        Noise-free band values of the N training spectra (any intensity).
    sigma : float
        Standard deviation of log band values (the relative noise).

    Returns
    -------
    generator of (rows, w, log_scale) : ``w`` of shape (m, N) normalised per row, and
    ``log_scale`` (m, N) the log intensity that best matches each training spectrum to the observation.
    """
    y = _centred_log(a)
    la_mean = np.log(np.maximum(a, 1e-300)).mean(axis=1)
    yy = np.sum(y ** 2, axis=1)
    for i in range(0, len(s), chunk):
        ls = np.log(np.maximum(s[i:i + chunk], 1e-300))
        x = ls - ls.mean(axis=1, keepdims=True)
        d2 = np.sum(x ** 2, axis=1)[:, None] + yy[None, :] - 2.0 * x @ y.T
        logw = -(d2 - d2.min(axis=1, keepdims=True)) / (2.0 * sigma ** 2)
        w = np.exp(logw)
        w /= w.sum(axis=1, keepdims=True)
        yield slice(i, i + len(x)), w, ls.mean(axis=1)[:, None] - la_mean[None, :]


def local_linear(s, a, targets, noise, k, *, seed=TRAIN_SEED, chunk=64):
    """Local linear regression of ``targets`` (N, P) on the centred log band values of the training spectra
    *with the benchmark's noise drawn on them* (one draw each, seed ``seed``), over the ``k`` nearest training
    points of each query (tricube weights): a nonparametric estimate of the posterior mean E[t | s], consistent
    as the sample grows (it does not need the likelihood).

    Parameters
    ----------
    s : array of shape (M, K)
        Observed band values.
    a : array of shape (N, K)
        Noise-free band values of the training spectra.
    targets : array of shape (N, P)
        Scale-free scored quantity of each training spectrum.
    """
    k = min(k, len(a) - 1)                  # a small training set (an empirical prior's quarter) caps k
    rng = np.random.default_rng(seed)
    an = np.maximum(a * (1.0 + noise * rng.standard_normal(a.shape)), 1e-12) if noise > 0 else a
    y = _centred_log(an)[:, :-1]            # the last coordinate is minus the sum of the others
    x_all = _centred_log(s)[:, :-1]
    out = np.zeros((len(s), targets.shape[1]))
    yy = np.sum(y ** 2, axis=1)
    for i in range(0, len(s), chunk):
        x = x_all[i:i + chunk]
        d2 = np.sum(x ** 2, axis=1)[:, None] + yy[None, :] - 2.0 * x @ y.T
        nn = np.argpartition(d2, k, axis=1)[:, :k + 1]
        for j in range(len(x)):
            idx = nn[j]
            d = np.sqrt(np.maximum(d2[j, idx], 0.0))
            wt = (1.0 - (d / d.max()) ** 3) ** 3
            X = np.hstack([np.ones((idx.size, 1)), y[idx] - x[j]]) * np.sqrt(wt)[:, None]
            coef = np.linalg.lstsq(X, targets[idx] * np.sqrt(wt)[:, None], rcond=None)[0]
            out[i + j] = coef[0]
    return out


def oracle_fit(truth, s, A):
    """The truth moved just enough to reproduce the noisy band values: ``truth + δ`` with δ of least curvature
    ‖D² δ‖² subject to ``A (truth + δ) = s`` (rows; not clipped).  An estimator that knows the truth's shape and
    honours the data exactly: its error is the noise's, seen through the camera."""
    W = A.shape[1]
    D = np.diff(np.eye(W), 2, axis=0)
    K = A.shape[0]
    M = np.block([[D.T @ D + 1e-10 * np.eye(W), A.T], [A, np.zeros((K, K))]])
    r = s - truth @ A.T
    rhs = np.hstack([np.zeros((len(s), W)), r])
    return truth + np.linalg.solve(M, rhs.T).T[:, :W]


#: Neighbour counts of the local linear regression tried; the choice is made on validation draws.
NEIGHBOURS = (100, 300, 1000, 3000)


def ess(w):
    return 1.0 / np.sum(w ** 2, axis=1)


# ------------------------------------------------------------------------------------------------------------
# lamps

def lamp_estimates(s, train, A, noise, sigma, xyz=None, k=None):
    """Linear, Bayes and (when ``k``) local linear estimates for noisy band values ``s`` (M, K) from a training
    set of spectra (N, W) (``xyz``: their XYZ, if already computed).

    Returns dict estimator -> (white Lab (M, 3), spectrum (M, W)), and the median ESS of the Bayes weights."""
    a = train @ A.T
    xyz = XYZ_on_grid(train, GRID_NM) if xyz is None else xyz
    Y = xyz[:, 1:2]
    U = unit_visible(train)
    nrm = np.linalg.norm(train[:, VIS], axis=1, keepdims=True)
    W_xyz = lmmse(xyz / Y, a / Y, noise)
    W_E = lmmse(U, a / nrm, noise)
    out = {"linear": (white_lab(s @ W_xyz.T), s @ W_E.T)}
    lab_train = white_lab(xyz)
    lab, spec, e = np.zeros((len(s), 3)), np.zeros((len(s), train.shape[1])), np.zeros(len(s))
    for rows, w, _ in posterior(s, a, sigma):
        lab[rows], spec[rows], e[rows] = w @ lab_train, w @ U, ess(w)
    out["Bayes"] = (lab, spec)
    if k is not None:
        t = local_linear(s, a, np.hstack([lab_train, U]), noise, k)
        out["local linear"] = (t[:, :3], t[:, 3:])
    return out, float(np.median(e))


def lamp_scores(est, truth):
    lab_t = white_lab(XYZ_on_grid(truth, GRID_NM))
    return {k: {"white": delta_e00(lab, lab_t), "angle": angles_deg(spec, truth),
                "smoothed": angles_deg(spec, truth, 20.0)} for k, (lab, spec) in est.items()}


def run_synthetic_lamps(name, test, gen, train_seed, n_train, cams, seeds, log, index=None):
    """Lamps ``test`` (N, W) estimated with the prior of the generator ``gen``; ``index``: each lamp's case
    number in the benchmark's set (for its noise seed; default 0..N-1)."""
    index = np.arange(len(test)) if index is None else np.asarray(index)
    train = gen(n_train, train_seed)
    xyz = XYZ_on_grid(train, GRID_NM)
    val = gen(300, VALIDATION_SEED + train_seed % 10)
    lab_val = white_lab(XYZ_on_grid(val, GRID_NM))
    rows = {}
    for cam_name, cam in cams.items():
        A = sc.band_matrix(cam)
        for noise in (0.0, NOISE):
            # settings chosen on held-in validation draws (mean white ΔE00), never on the benchmark's spectra
            s_val = noisy_bands(val @ A.T, noise, [VALIDATION_SEED + i for i in range(len(val))])
            if noise > 0:
                sigma = noise
            else:
                sigma = min(BANDWIDTHS, key=lambda bw: np.mean(delta_e00(
                    lamp_estimates(s_val, train, A, 0.0, bw, xyz)[0]["Bayes"][0], lab_val)))
            kk = min(NEIGHBOURS, key=lambda k: np.mean(delta_e00(
                white_lab_ll(s_val, train, A, noise, k, xyz), lab_val)))
            per_seed = []
            for j in range(seeds if noise > 0 else 1):
                sd = _noise_seeds(int(index.max()) + 1, j, lamp=True)
                s = noisy_bands(test @ A.T, noise, [sd[i] for i in index])
                est, e = lamp_estimates(s, train, A, noise, sigma, xyz, k=kk)
                quarter, _ = lamp_estimates(s, train[: n_train // 4], A, noise, sigma, xyz[: n_train // 4], k=kk)
                est["local linear N/4"] = quarter["local linear"]
                o = oracle_fit(test, s, A)
                est["oracle fit"] = (white_lab(XYZ_on_grid(o, GRID_NM)), o)
                per_seed.append((lamp_scores(est, test), e))
            rows[(name, cam_name, noise)] = (per_seed, {"bw": sigma if noise == 0 else None, "k": kk})
            log(f"{name}, {cam_name}, noise {noise:.0%} (k {kk})")
    return rows


def white_lab_ll(s, train, A, noise, k, xyz):
    """White-point Lab of the local linear estimate alone (for choosing ``k``)."""
    return local_linear(s, train @ A.T, white_lab(xyz), noise, k)


def _noise_seeds(n, k, lamp):
    """Seed 0: the benchmark's own noise draws (lamp i: SEED + 7 i; reflectance i: SEED + i); others: new ones."""
    if k == 0:
        return [bg.SEED + (7 * i if lamp else i) for i in range(n)]
    return [10_000 * k + i for i in range(n)]


def run_measured(lamps, smooth_names, cams, seeds, log):
    """Leave-one-out over the measured lamps: each lamp of ``lamps`` (the benchmark's, all or the quick subset)
    with every measured lamp within 3° of it out of the training set (every measured lamp shipped)."""
    from reflectfit.spectral.illuminant.library import all_measured

    allm = all_measured()
    names = [n for n, _, _ in lamps]
    E = np.array([e for _, e, _ in lamps])
    pool = np.array([allm[n] for n in sorted(allm)])
    near = np.degrees(np.arccos(np.clip(unit_visible(E)[:, VIS] @ unit_visible(pool)[:, VIS].T, -1.0, 1.0))) < 3.0
    xyz = XYZ_on_grid(pool, GRID_NM)
    rows = {}
    for cam_name, cam in cams.items():
        A = sc.band_matrix(cam)
        for noise in (0.0, NOISE):
            per_seed = []
            for k in range(seeds if noise > 0 else 1):
                s_all = noisy_bands(E @ A.T, noise, _noise_seeds(len(E), k, lamp=True))
                ests = {"linear": ([], []), "Bayes": ([], [])}
                for i in range(len(E)):
                    est, _ = lamp_estimates(s_all[i:i + 1], pool[~near[i]], A, noise,
                                            noise if noise > 0 else sc.MODEL_FLOOR, xyz[~near[i]])
                    for key, (lab, spec) in est.items():
                        ests[key][0].append(lab[0])
                        ests[key][1].append(spec[0])
                est = {k2: (np.array(v[0]), np.array(v[1])) for k2, v in ests.items()}
                o = oracle_fit(E, s_all, A)
                est["oracle fit"] = (white_lab(XYZ_on_grid(o, GRID_NM)), o)
                sc_all = lamp_scores(est, E)
                smooth = np.array([n in smooth_names for n in names])
                per_seed.append(({k2: {m: v[m] for m in v} for k2, v in sc_all.items()}, float("nan"), smooth))
            info = {"bw": sc.MODEL_FLOOR if noise == 0 else None, "k": None}
            rows[("measured LOO", cam_name, noise)] = ([(p[0], p[1]) for p in per_seed], info)
            rows[("smooth measured", cam_name, noise)] = (
                [({k2: {m: v[m][p[2]] for m in v} for k2, v in p[0].items()}, p[1]) for p in per_seed], info)
            log(f"measured LOO, {cam_name}, noise {noise:.0%}")
    return rows


# ------------------------------------------------------------------------------------------------------------
# reflectances

def reflectance_estimates(b, train, EA, noise, sigma, k=None):
    """Linear, Bayes and (when ``k``) local linear reflectance estimates from body band values ``b`` (M, K) under
    one known lamp (``EA = A · diag(E)``, shape (K, W)); returns dict estimator -> spectra (M, W), and the
    median ESS."""
    a = train @ EA.T
    out = {"linear": b @ lmmse(train, a, noise).T}
    spec, e = np.zeros((len(b), train.shape[1])), np.zeros(len(b))
    for rows, w, log_scale in posterior(b, a, sigma):
        spec[rows], e[rows] = (w * np.exp(log_scale)) @ train, ess(w)
    out["Bayes"] = spec
    if k is not None:
        out["local linear"] = local_linear(b, a, unit_visible(train), noise, k)
    return out, float(np.median(e))


def reflectance_scores(est, truth, d65):
    keys = list(est)
    d = np.array([sc.body_colour_delta_e00(np.array([est[k][i] for k in keys]), truth[i], d65)
                  for i in range(len(truth))])
    return {k: {"d65": d[:, j]} for j, k in enumerate(keys)}


def _by_light(test, seeds):
    """Index sets per lamp (the benchmark's assignment: reflectance i under LIGHTS[i % 4]) and the band noise
    seeds of each."""
    n = len(test)
    for j, L in enumerate(bg.LIGHTS):
        idx = np.arange(j, n, len(bg.LIGHTS))
        yield L, idx, [seeds[i] for i in idx]


def _refl_pass(test, train, A, lights, noise, sigma, k, seeds, quarter=False):
    est = {}
    es = []
    for L, idx, sd in _by_light(test, seeds):
        EA = A * lights[L][None, :]
        b = noisy_bands(test[idx] @ EA.T, noise, sd)
        e_L, e = reflectance_estimates(b, train, EA, noise, sigma, k)
        e_L["oracle fit"] = oracle_fit(test[idx], b, EA)
        if quarter:
            e_L["local linear N/4"] = reflectance_estimates(b, train[: len(train) // 4], EA, noise, sigma,
                                                            k)[0]["local linear"]
        es.append(e)
        for key, v in e_L.items():
            est.setdefault(key, np.zeros_like(test))[idx] = v
    return est, float(np.median(es))


def run_reflectances(sets, cams, seeds, log):
    """``sets``: (name, test spectra, training spectra, synthetic?) — a synthetic set gets its settings chosen on
    validation draws of the generator, the others on 200 spectra held out of their own training set."""
    d65 = named_illuminant("D65")
    lights = {L: named_illuminant(L)(GRID_NM) for L in bg.LIGHTS}
    rows = {}
    for set_name, spectra, train, synthetic in sets:
        test = np.array(spectra)
        if synthetic:
            val, fit = smooth_reflectances(200, VALIDATION_SEED + 2), train
        else:
            # held-in split of the empirical prior itself: 200 of its spectra against the rest
            pick = np.random.default_rng(VALIDATION_SEED).permutation(len(train))
            val, fit = train[pick[:200]], train[pick[200:]]
        vseeds = [VALIDATION_SEED + i for i in range(len(val))]
        for cam_name, cam in cams.items():
            A = sc.band_matrix(cam)
            for noise in (0.0, NOISE):
                def val_err(sig, k):
                    est, _ = _refl_pass(val, fit, A, lights, noise, sig, k, vseeds)
                    key = "Bayes" if k is None else "local linear"
                    return float(np.mean(reflectance_scores({key: est[key]}, val, d65)[key]["d65"]))
                # settings chosen on held-in validation spectra (mean ΔE00 D65), not on the benchmark's spectra
                sigma = noise if noise > 0 else min(BANDWIDTHS, key=lambda bw: val_err(bw, None))
                kk = min(NEIGHBOURS, key=lambda k: val_err(sigma, k))
                per_seed = []
                for j in range(seeds if noise > 0 else 1):
                    est, e = _refl_pass(test, train, A, lights, noise, sigma, kk,
                                        _noise_seeds(len(test), j, lamp=False), quarter=True)
                    per_seed.append((reflectance_scores(est, test, d65), e))
                rows[(set_name, cam_name, noise)] = (per_seed, {"bw": sigma if noise == 0 else None, "k": kk})
                log(f"reflectances {set_name}, {cam_name}, noise {noise:.0%} (k {kk})")
    return rows


# ------------------------------------------------------------------------------------------------------------
# the table

def _stats(per_seed, est, metric):
    """(median, 90th) of seed 0, and the range of each over all seeds."""
    meds = [np.percentile(p[0][est][metric], 50) for p in per_seed]
    p90s = [np.percentile(p[0][est][metric], 90) for p in per_seed]
    return meds, p90s


def _fmt(meds, p90s):
    if len(meds) == 1:
        return f"{meds[0]:.2f} / {p90s[0]:.2f}"
    return (f"{meds[0]:.2f} / {p90s[0]:.2f} ({min(meds):.2f}–{max(meds):.2f} / "
            f"{min(p90s):.2f}–{max(p90s):.2f})")


def print_table(rows, cam_names, seeds):
    print("| population | metric | camera | noise | n | ESS | linear | Bayes | local linear | local linear N/4 "
          "| oracle fit | ours | target |")
    print("|---|---|---|---|---:|---:|---|---|---|---|---|---|---|")
    metrics = {"white": "white ΔE00", "angle": "angle °", "smoothed": "smoothed angle °", "d65": "ΔE00 D65"}
    recorded = ours_from_results()
    order = ["synthetic smooth", "smooth measured", SMOOTH_PRIOR, "measured LOO", "synthetic LED", "synthetic",
             "Munsell", "TM-30 R4880", "ColorChecker", "CIE TCS + CQS VS", "reflectances (all sets)"]
    for pop in order:
        for metric in metrics:
            for noise in (0.0, NOISE):
                for ci, cam in enumerate(cam_names):
                    key = (pop, cam, noise)
                    if key not in rows or metric not in rows[key][0][0][0]["linear"]:
                        continue
                    per_seed, info = rows[key]
                    n = len(per_seed[0][0]["linear"][metric])
                    cells = []
                    for est in ("linear", "Bayes", "local linear", "local linear N/4", "oracle fit"):
                        cells.append(_fmt(*_stats(per_seed, est, metric)) if est in per_seed[0][0] else "—")
                    base = "smooth measured" if pop == SMOOTH_PRIOR else pop
                    ours = recorded.get((base, noise), {}).get(metric) if noise in (0.0, 0.02) else None
                    ours = ours[CAMERA_ORDER.index(cam)] if ours is not None and cam in CAMERA_ORDER else None
                    if ours is not None:
                        med = "—" if ours[0] is None else f"{ours[0]:.2f}"
                        ours = f"{med} / {ours[1]:.2f}"
                    else:
                        ours = "—"
                    tgt = [f"{'median' if q == 50 else '90th'} ≤ {lim * (2 if noise else 1):g}"
                           for (p, m, q), lim in TARGETS.items() if p == base and m == metric]
                    e = per_seed[0][1]
                    ess_s = "—" if not np.isfinite(e) else f"{e:.0f}"
                    opts = [f"bw {info['bw']:g}"] if info and info.get("bw") else []
                    opts += [f"k {info['k']}"] if info and info.get("k") else []
                    nz = f"{noise:.0%}" + (f" ({', '.join(opts)})" if opts else "")
                    print(f"| {pop} | {metrics[metric]} | {cam} | {nz} | {n} | {ess_s} | {' | '.join(cells)} "
                          f"| {ours} | {', '.join(tgt) or '—'} |")
    print()
    spread = (f"; in brackets the range of each over {seeds} noise seeds (the benchmark's and {seeds - 1} more)"
              if seeds > 1 else "")
    print(f"Cells: median / 90th percentile on the benchmark's own noise draws (seed 0){spread}. ESS: median "
          f"effective sample size of the Bayes weights. bw: the noise-free Bayes bandwidth (log band units); k: the "
          f"local linear regression's neighbour count (both chosen on validation draws). Targets: the issue's "
          f"(twice the noise-free limit for the noisy rows).\n")


def pool_reflectances(rows, cam_names):
    """All reflectance sets together, as the benchmark's target row does."""
    sets = {k[0] for k in rows if k[0] in ("synthetic", "Munsell", "TM-30 R4880", "ColorChecker",
                                            "CIE TCS + CQS VS")}
    for cam in cam_names:
        for noise in (0.0, NOISE):
            parts = [rows[(s, cam, noise)][0] for s in sorted(sets) if (s, cam, noise) in rows]
            if not parts:
                continue
            per_seed = []
            for k in range(len(parts[0])):
                d = {est: {"d65": np.concatenate([p[k][0][est]["d65"] for p in parts])}
                     for est in parts[0][0][0] if all(est in p[k][0] for p in parts)}
                per_seed.append((d, float("nan")))
            rows[("reflectances (all sets)", cam, noise)] = (per_seed, {})


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="the benchmark's quick subsets, small training samples")
    ap.add_argument("--seeds", type=int, default=None, help="noise seeds at 2 %% (default 4; quick 2)")
    ap.add_argument("--only", choices=("lamps", "reflectances"), default=None, help="run one part")
    ap.add_argument("--train", type=int, default=None,
                    help="training draws per synthetic population (default 60000; quick 15000)")
    ap.add_argument("--noise", type=float, default=0.02,
                    help="relative band noise of the noisy rows (default 0.02, the benchmark's)")
    args = ap.parse_args()
    global NOISE
    if not (0.0 < args.noise < 0.5):
        sys.exit("noise_floor: --noise must be a relative standard deviation in (0, 0.5), e.g. 0.02")
    NOISE = args.noise
    seeds = args.seeds if args.seeds is not None else (2 if args.quick else 4)
    if seeds < 1:
        sys.exit("noise_floor: --seeds must be at least 1")
    n_train = args.train if args.train is not None else (15_000 if args.quick else 60_000)
    if n_train < 4 * max(NEIGHBOURS) + 4:
        sys.exit(f"noise_floor: --train must be at least {4 * max(NEIGHBOURS) + 4} (a quarter of it holds the "
                 f"largest neighbour count, {max(NEIGHBOURS)})")
    cams = bg.cameras()
    t0 = time.perf_counter()

    def log(msg):
        print(f"[{time.perf_counter() - t0:6.0f} s] {msg}", file=sys.stderr, flush=True)

    rows = {}
    if args.only in (None, "lamps"):
        sets = bg.lamp_sets(args.quick)
        rows.update(run_synthetic_lamps("synthetic smooth", np.array([e for _, e, _ in sets["synthetic smooth"]]),
                                        smooth_lamps, TRAIN_SEED, n_train, cams, seeds, log))
        rows.update(run_synthetic_lamps("synthetic LED", np.array([e for _, e, _ in sets["synthetic LED"]]),
                                        phosphor_leds, TRAIN_SEED + 1, n_train, cams, seeds, log))
        rows.update(run_measured(sets["measured LOO"], {n for n, _, _ in sets["smooth measured"]}, cams, seeds,
                                 log))
        names = [n for n, _, _ in sets["measured LOO"]]
        rows.update(run_synthetic_lamps(SMOOTH_PRIOR, np.array([e for _, e, _ in sets["smooth measured"]]),
                                        smooth_lamps, TRAIN_SEED, n_train, cams, seeds, log,
                                        index=[names.index(n) for n, _, _ in sets["smooth measured"]]))
    if args.only in (None, "reflectances"):
        rsets = []
        for set_name, spectra, basis in bg.reflectance_sets(args.quick):
            if set_name == "synthetic":
                rsets.append((set_name, spectra, smooth_reflectances(n_train, TRAIN_SEED + 2), True))
            else:
                # shuffled once, so that a quarter of it (local linear N/4) mixes the sources
                R = np.clip(basis.spectra(), 0.0, 1.0)
                rsets.append((set_name, spectra, R[np.random.default_rng(TRAIN_SEED).permutation(len(R))], False))
        rows.update(run_reflectances(rsets, cams, seeds, log))
        pool_reflectances(rows, list(cams))
    print("## Noise floor: the best estimators for the populations (linear MMSE, Bayes posterior mean)\n")
    print_table(rows, list(cams), seeds)
    print(f"<!-- Produced by: PYTHONPATH=. python benchmarks/noise_floor.py{' --quick' if args.quick else ''}"
          f"{' --seeds %d' % args.seeds if args.seeds is not None else ''}{' --only ' + args.only if args.only else ''}"
          f"{' --train %d' % args.train if args.train is not None else ''}"
          f"{' --noise %g' % args.noise if args.noise != 0.02 else ''} "
          f"({time.perf_counter() - t0:.0f} s, training samples {n_train}, shared 2-core machine) -->")


if __name__ == "__main__":
    main()
