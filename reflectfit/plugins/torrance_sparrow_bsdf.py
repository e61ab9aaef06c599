"""The spectral Torrance–Sparrow BSDF ``torrance_sparrow`` — the one implementation of the model.

Implements eq. (1) of Tanaka & Tominaga, "Estimation of a 3D Spectral Reflection Model for Color Image
Rendering" (SPEC §1), as a Mitsuba 3 BSDF:

    f(ωi, ωo) = α S(λ)  +  β D(φ; γ) G(N, V, L) F(θQ; n(λ)) / (cosθi cosθr)

with D = exp(−ln2 φ²/γ²) (φ the angle between N and H), the V-groove attenuation
G = min(1, 2(N·H)(N·V)/(V·H), 2(N·H)(N·L)/(V·H)) and the exact unpolarised Fresnel reflectance F of a dielectric
of refractive index n at θQ (the angle between V and H). Mitsuba's ``eval`` returns f·cosθ of the light
direction, so a point source of radiant intensity E at distance d gives the reflected radiance of eq. (1),
Y = E/d² [α cosθi S + β D G F / cosθr].

Components: 0 is the body (diffuse) lobe, 1 the interface (glossy) lobe. Sampling is a mixture of cosine-weighted
hemisphere sampling (body) and sampling of the half vector H with φ Rayleigh-distributed (σ = γ/√(2 ln2), the
small-angle form of D sinφ, truncated at φ = π/2) and uniform azimuth (interface); ``pdf`` returns exactly the
density of that mixture. The lobe is chosen with a probability proportional to each lobe's approximate albedo
(π α S̄ against β F 4πγ²/ln2), clamped to [0.05, 0.95].

Parameters (XML / ``mi.load_dict``)
-----------------------------------
reflectance : spectrum or texture, default 0.5
    Body reflectance S(λ), 0..1; a texture may vary it over the surface.
alpha : float, default 1/π
    Body weight α (dimensionless). α S = 1/π is a white Lambertian surface.
beta : float, default 0.1
    Interface weight β (absorbs the normalisation of D).
gamma : float, default 0.1
    Roughness γ of the facet distribution, radians (> 0).
n : float or spectrum, default 1.5
    Refractive index of the dielectric interface (> 1).

All of α, β, γ, n and the reflectance's values are exposed through ``traverse`` as differentiable, under the
names of :data:`PARAMETERS`; :func:`traverse_keys` finds them in a ``mi.traverse`` of a scene or of the BSDF.

:class:`LobeProbe` evaluates this plugin lobe by lobe at given directions and wavelengths (no rendering): the
classical image fit and the goniospectral fit use it, so that they fit the same code that renders.
"""

import math

import drjit as dr
import mitsuba as mi
import numpy as np

from .variants import VariantPlugin

__all__ = [
    "TorranceSparrowBSDF",
    "LobeProbe",
    "PARAMETERS",
    "traverse_keys",
    "bsdf_class",
    "facet_distribution",
    "geometric_attenuation",
    "fresnel_dielectric",
    "register",
    "PLUGIN_NAME",
    "BODY",
    "INTERFACE",
]

PLUGIN_NAME = "torrance_sparrow"
#: Components (lobes): ``BODY`` the diffuse α S(λ) lobe, ``INTERFACE`` the β D G F / cosθr lobe.
BODY, INTERFACE = 0, 1
#: The plugin's parameters: XML property names, and the names ``traverse`` gives them (α, β, γ in radians, n,
#: S(λ)). In a ``mi.traverse`` of a scene they sit under the BSDF's place in the scene (see :func:`traverse_keys`).
PARAMETERS = ("alpha", "beta", "gamma", "n", "reflectance")
_LN2 = math.log(2.0)
_PHI_MAX = 0.5 * math.pi


def facet_distribution(cos_phi, gamma_rad):
    """D(φ; γ) = exp(−ln2 φ²/γ²), φ = arccos(N·H) in radians (SPEC §1; not a normalised NDF)."""
    phi = dr.acos(dr.clip(cos_phi, -1.0, 1.0))
    return dr.exp(-_LN2 * dr.square(phi) / dr.square(gamma_rad))


def geometric_attenuation(cos_nh, cos_nv, cos_nl, cos_vh):
    """Torrance–Sparrow V-groove attenuation G = min(1, 2(N·H)(N·V)/(V·H), 2(N·H)(N·L)/(V·H))."""
    inv = 2.0 * cos_nh * dr.rcp(dr.maximum(cos_vh, 1e-12))
    return dr.minimum(1.0, dr.minimum(inv * cos_nv, inv * cos_nl))


def fresnel_dielectric(cos_q, n):
    """Exact unpolarised Fresnel reflectance of light arriving from air (index 1) on a dielectric of index n ≥ 1
    at incidence cosθQ = ``cos_q`` (Born & Wolf; the form used by Cook & Torrance, 1982)::

        g = sqrt(n² − 1 + c²),  F = ½ (g−c)²/(g+c)² [1 + (c(g+c)−1)² / (c(g−c)+1)²]
    """
    c = dr.clip(cos_q, 1e-8, 1.0)
    g = dr.sqrt(dr.maximum(dr.square(n) - 1.0 + dr.square(c), 0.0))
    a = dr.square((g - c) * dr.rcp(g + c))
    b = dr.square((c * (g + c) - 1.0) * dr.rcp(c * (g - c) + 1.0))
    return 0.5 * a * (1.0 + b)


def _sigma(gamma_rad):
    """Standard deviation of the Gaussian in φ that equals D: exp(−φ²/2σ²) = exp(−ln2 φ²/γ²)."""
    return gamma_rad * (1.0 / math.sqrt(2.0 * _LN2))


class _TorranceSparrowMethods:
    """The methods of the BSDF, independent of the Mitsuba variant.

    A Python BSDF must derive from the ``mi.BSDF`` of the variant it is used in (``mitsuba.llvm_ad_spectral.BSDF``
    and ``mitsuba.scalar_spectral.BSDF`` are different classes; nanobind allows a single base), so
    :func:`bsdf_class` copies these methods into a subclass of the current variant's ``mi.BSDF``. Everything here
    looks ``mi.*`` up at call time."""

    def __init__(self, props):
        mi.BSDF.__init__(self, props)
        if "reflectance" in props:
            self.m_reflectance = props.get_texture("reflectance")
        else:
            self.m_reflectance = mi.load_dict({"type": "uniform", "value": 0.5})
        if "n" in props:
            self.m_n = props.get_texture("n")
        else:
            self.m_n = mi.load_dict({"type": "uniform", "value": 1.5})
        self.m_alpha = mi.Float(props.get("alpha", 1.0 / math.pi))
        self.m_beta = mi.Float(props.get("beta", 0.1))
        self.m_gamma = mi.Float(props.get("gamma", 0.1))
        for name, value in (("alpha", self.m_alpha), ("beta", self.m_beta)):
            if dr.any(value < 0.0):
                raise ValueError(f"torrance_sparrow: '{name}' must be >= 0")
        if dr.any(self.m_gamma <= 0.0):
            raise ValueError("torrance_sparrow: 'gamma' (radians) must be > 0")
        body = mi.BSDFFlags.DiffuseReflection | mi.BSDFFlags.FrontSide
        interface = mi.BSDFFlags.GlossyReflection | mi.BSDFFlags.FrontSide
        self.m_components = [body, interface]
        self.m_flags = body | interface
        self._update_means()

    # -- helpers ------------------------------------------------------------------------------------------
    def _update_means(self):
        """Wavelength-averaged S and n, used only to choose between the lobes when sampling (detached).

        The means and α, β, γ are opaque (values in memory, not constants compiled into the kernels): a kernel is
        then the same for any values, so Dr.Jit reuses it (in memory and from its disk cache) when they change —
        at every step of a texture refinement, whose texture's mean changes, and for every new object."""
        self.m_mean_reflectance = dr.detach(mi.Float(self.m_reflectance.mean()))
        self.m_mean_n = dr.detach(mi.Float(self.m_n.mean()))
        dr.make_opaque(self.m_mean_reflectance, self.m_mean_n, self.m_alpha, self.m_beta, self.m_gamma)

    def _lobe_enabled(self, ctx):
        return (ctx.is_enabled(mi.BSDFFlags.DiffuseReflection, BODY),
                ctx.is_enabled(mi.BSDFFlags.GlossyReflection, INTERFACE))

    def _interface_probability(self, ctx, cos_r):
        """Probability of sampling the interface lobe (a deterministic function of the view direction)."""
        has_body, has_interface = self._lobe_enabled(ctx)
        if not has_interface:
            return mi.Float(0.0)
        if not has_body:
            return mi.Float(1.0)
        alpha, beta, gamma = dr.detach(self.m_alpha), dr.detach(self.m_beta), dr.detach(self.m_gamma)
        w_body = math.pi * alpha * self.m_mean_reflectance
        f0 = fresnel_dielectric(dr.maximum(cos_r, 1e-4), self.m_mean_n)
        w_interface = beta * f0 * dr.minimum(4.0 * math.pi * dr.square(gamma) / _LN2, 2.0 * math.pi)
        p = w_interface * dr.rcp(dr.maximum(w_body + w_interface, 1e-12))
        return dr.clip(dr.select(w_body + w_interface > 0.0, p, 0.5), 0.05, 0.95)

    def _half_vector_pdf(self, cos_phi):
        """Solid-angle density of the sampled half vector H (Rayleigh in φ truncated at π/2, uniform azimuth)."""
        sigma = _sigma(dr.detach(self.m_gamma))
        phi = dr.acos(dr.clip(cos_phi, -1.0, 1.0))
        norm = 1.0 - dr.exp(-_PHI_MAX * _PHI_MAX / (2.0 * dr.square(sigma)))
        p_phi = phi * dr.exp(-dr.square(phi) / (2.0 * dr.square(sigma))) / (dr.square(sigma) * norm)
        sin_phi = dr.sin(phi)
        ratio = dr.select(sin_phi > 1e-7, p_phi / (2.0 * math.pi * dr.maximum(sin_phi, 1e-7)),
                          1.0 / (2.0 * math.pi * dr.square(sigma) * norm))
        return dr.select((cos_phi > 0.0) & (phi <= _PHI_MAX), ratio, 0.0)

    def _terms(self, ctx, si, wo, active):
        """Body and interface values of f·cosθi (eq. (1) without E/d²) for view si.wi and light wo."""
        cos_r = mi.Frame3f.cos_theta(si.wi)   # view V
        cos_i = mi.Frame3f.cos_theta(wo)      # light L
        active = active & (cos_i > 0.0) & (cos_r > 0.0)
        has_body, has_interface = self._lobe_enabled(ctx)
        value = dr.zeros(mi.Spectrum)
        if has_body:
            S = self.m_reflectance.eval(si, active)
            value += self.m_alpha * S * cos_i
        if has_interface:
            H = dr.normalize(si.wi + wo)
            cos_phi = mi.Frame3f.cos_theta(H)
            cos_q = dr.dot(si.wi, H)
            D = facet_distribution(cos_phi, self.m_gamma)
            G = geometric_attenuation(cos_phi, cos_r, cos_i, cos_q)
            F = fresnel_dielectric(cos_q, self.m_n.eval(si, active))
            value += self.m_beta * D * G * F * dr.rcp(dr.maximum(cos_r, 1e-12))
        return dr.select(active, value, 0.0), active

    # -- BSDF interface -----------------------------------------------------------------------------------
    def eval(self, ctx, si, wo, active=True):
        value, _ = self._terms(ctx, si, wo, active)
        return value

    def pdf(self, ctx, si, wo, active=True):
        cos_r = mi.Frame3f.cos_theta(si.wi)
        cos_i = mi.Frame3f.cos_theta(wo)
        active = active & (cos_i > 0.0) & (cos_r > 0.0)
        p_int = self._interface_probability(ctx, cos_r)
        H = dr.normalize(si.wi + wo)
        cos_q = dr.dot(wo, H)
        pdf_interface = self._half_vector_pdf(mi.Frame3f.cos_theta(H)) * dr.rcp(4.0 * dr.maximum(cos_q, 1e-12))
        pdf_interface = dr.select(cos_q > 0.0, pdf_interface, 0.0)
        pdf_body = mi.warp.square_to_cosine_hemisphere_pdf(wo)
        pdf = (1.0 - p_int) * pdf_body + p_int * pdf_interface
        return dr.select(active, pdf, 0.0)

    def eval_pdf(self, ctx, si, wo, active=True):
        value, _ = self._terms(ctx, si, wo, active)
        return value, self.pdf(ctx, si, wo, active)

    def sample(self, ctx, si, sample1, sample2, active=True):
        cos_r = mi.Frame3f.cos_theta(si.wi)
        active = active & (cos_r > 0.0)
        p_int = self._interface_probability(ctx, cos_r)
        choose_interface = sample1 < p_int

        # interface lobe: half vector with φ ~ Rayleigh(σ) truncated at π/2, azimuth uniform
        sigma = _sigma(dr.detach(self.m_gamma))
        norm = 1.0 - dr.exp(-_PHI_MAX * _PHI_MAX / (2.0 * dr.square(sigma)))
        phi = sigma * dr.sqrt(-2.0 * dr.log(dr.maximum(1.0 - sample2.x * norm, 1e-30)))
        sin_phi, cos_phi = dr.sincos(phi)
        sin_az, cos_az = dr.sincos(2.0 * math.pi * sample2.y)
        H = mi.Vector3f(sin_phi * cos_az, sin_phi * sin_az, cos_phi)
        wo_interface = 2.0 * dr.dot(si.wi, H) * H - si.wi
        # body lobe: cosine-weighted hemisphere
        wo_body = mi.warp.square_to_cosine_hemisphere(sample2)

        bs = dr.zeros(mi.BSDFSample3f)
        bs.wo = dr.select(choose_interface, wo_interface, wo_body)
        bs.eta = 1.0
        bs.sampled_component = dr.select(choose_interface, mi.UInt32(INTERFACE), mi.UInt32(BODY))
        bs.sampled_type = dr.select(choose_interface, mi.UInt32(+mi.BSDFFlags.GlossyReflection),
                                    mi.UInt32(+mi.BSDFFlags.DiffuseReflection))
        value, ok = self._terms(ctx, si, bs.wo, active)
        bs.pdf = self.pdf(ctx, si, bs.wo, active)
        ok = ok & (bs.pdf > 0.0)
        bs.pdf = dr.select(ok, bs.pdf, 0.0)
        weight = dr.select(ok, value * dr.rcp(dr.maximum(bs.pdf, 1e-30)), 0.0)
        return bs, weight

    def traverse(self, callback):
        for name, value in zip(PARAMETERS, (self.m_alpha, self.m_beta, self.m_gamma, self.m_n,
                                            self.m_reflectance)):
            callback.put(name, value, mi.ParamFlags.Differentiable)

    def parameters_changed(self, keys):
        self._update_means()

    def to_string(self):
        return (f"TorranceSparrowBSDF[alpha={self.m_alpha}, beta={self.m_beta}, gamma={self.m_gamma}, "
                f"n={self.m_n}, reflectance={self.m_reflectance}]")


_PLUGIN = VariantPlugin(_TorranceSparrowMethods, base="BSDF", plugin_name=PLUGIN_NAME,
                        class_name="TorranceSparrowBSDF", module=__name__,
                        doc="Spectral Torrance–Sparrow BSDF (SPEC §1). See the module docstring for parameters "
                            "and sampling.")


def bsdf_class():
    """The ``torrance_sparrow`` BSDF class of the current Mitsuba variant (a subclass of its ``mi.BSDF``),
    created once per variant."""
    return _PLUGIN.cls()


#: The BSDF class of the variant active when this module was imported (see :func:`bsdf_class` for others).
TorranceSparrowBSDF = bsdf_class()


def register():
    """Register ``torrance_sparrow`` with Mitsuba for the current variant (idempotent)."""
    _PLUGIN.register()


def traverse_keys(scene_params, prefix=""):
    """The ``mi.traverse`` keys of one ``torrance_sparrow`` BSDF's parameters.

    Parameters
    ----------
    scene_params : mitsuba.SceneParameters
        ``mi.traverse`` of a scene or of the BSDF itself.
    prefix : str
        The BSDF's place in the scene, with its trailing dot (``"object."`` for a top-level BSDF of id
        ``object``; ``""`` for a traverse of the BSDF itself).

    Returns
    -------
    dict
        Of the names in :data:`PARAMETERS` found: ``alpha``, ``beta``, ``gamma`` → their key; ``n`` and
        ``reflectance`` → the key of their values (``….value`` of a uniform spectrum, ``….values`` of a regular
        one, ``….data`` — the (H, W, C) tensor — of a ``spectral_bitmap`` texture, or the name itself).
    """
    keys = set(scene_params.keys())
    out = {}
    for name in PARAMETERS:
        for key in (f"{prefix}{name}", f"{prefix}{name}.value", f"{prefix}{name}.values", f"{prefix}{name}.data"):
            if key in keys:
                out[name] = key
                break
    return out


class LobeProbe:
    """The plugin's ``eval`` lobe by lobe at given directions and wavelengths, per unit weight.

    One Mitsuba lane per direction pair: ``si.wi`` is the view direction V, ``wo`` the light direction L (both in
    the local frame, normal +z), and the lane's four wavelengths are all that pair's wavelength. The BSDF has
    α = β = 1, and :meth:`eval` returns what the renderer's ``eval`` returns, f·cosθi (1/sr), of one lobe
    alone: S(λ) cosθi for ``BODY``, D G F / cosθr for ``INTERFACE``.

    Parameters
    ----------
    wi, wo : array_like of shape (..., 3)
        View and light directions in the local frame (unit vectors).
    wavelengths_nm : float or array_like of shape (...)
        Wavelength of each pair, nm.
    gamma_rad : float
        Initial roughness γ (radians), see :meth:`set`.
    n : float or dict
        Refractive index: a number, or a Mitsuba spectrum dict (then :meth:`set` cannot change it).
    reflectance : float or dict
        Body reflectance S(λ): a number or a Mitsuba spectrum dict (default 1: the body lobe per unit α S).

    Notes
    -----
    Needs a vectorised (``*_ad_*``) Mitsuba variant: all pairs are evaluated at once.
    """

    def __init__(self, wi, wo, wavelengths_nm=550.0, *, gamma_rad=0.1, n=1.5, reflectance=1.0):
        from ..errors import ReflectfitError

        if mi.variant().startswith("scalar"):
            raise ReflectfitError(f"the lobe probe evaluates all directions at once and needs a vectorised Mitsuba "
                                  f"variant (llvm_ad_spectral, cuda_ad_spectral), not {mi.variant()}")
        register()
        wi = np.asarray(wi, np.float64)
        wo = np.asarray(wo, np.float64)
        self.shape = wi.shape[:-1]
        wi, wo = wi.reshape(-1, 3), wo.reshape(-1, 3)
        count = wi.shape[0]
        si = dr.zeros(mi.SurfaceInteraction3f, count)
        si.wi = mi.Vector3f(wi.T.astype(np.float32))
        wl = np.broadcast_to(np.asarray(wavelengths_nm, np.float32).reshape(-1) if np.ndim(wavelengths_nm)
                             else np.float32(wavelengths_nm), (count,))
        wl = mi.Float(np.ascontiguousarray(wl))
        si.wavelengths = mi.Spectrum(wl, wl, wl, wl)
        self._si = si
        self._wo = mi.Vector3f(wo.T.astype(np.float32))

        def texture(v):
            return v if isinstance(v, dict) else {"type": "uniform", "value": float(v)}

        self.bsdf = mi.load_dict({"type": PLUGIN_NAME, "alpha": 1.0, "beta": 1.0, "gamma": float(gamma_rad),
                                  "n": texture(n), "reflectance": texture(reflectance)})
        self.params = mi.traverse(self.bsdf)
        self.keys = traverse_keys(self.params)

    def set(self, *, gamma_rad=None, n=None):
        """Set γ (radians) and/or a scalar n."""
        if gamma_rad is not None:
            self.params[self.keys["gamma"]] = mi.Float(float(gamma_rad))
        if n is not None:
            self.params[self.keys["n"]] = mi.Float(float(n))
        self.params.update()

    def eval(self, component):
        """f·cosθi (1/sr) of lobe ``component`` (:data:`BODY` or :data:`INTERFACE`) per unit α or β, array of
        the directions' shape (float64; 0 below either horizon)."""
        ctx = mi.BSDFContext()
        ctx.component = int(component)
        value = self.bsdf.eval(ctx, self._si, self._wo)
        f = np.array(value[0], dtype=np.float64)
        return f.reshape(self.shape)
