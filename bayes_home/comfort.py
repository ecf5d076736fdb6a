"""Thermal comfort: Fanger's PMV/PPD after ISO 7730:2005, and the occupants' comfort penalty.

The PMV model follows the reference code of ISO 7730:2005 Annex D line by line, including its
damped fixed-point iteration for the clothing surface temperature, so that results agree with
the standard's Table D.1 and with ``pythermalcomfort.models.pmv_ppd_iso``. Everything is plain
JAX: it broadcasts over all inputs, runs under ``jax.jit`` and ``jax.vmap`` and works in float32.

Applicability limits. ISO 7730 Clause 4 recommends the model only for the input ranges in
``ISO_7730_LIMITS`` (the same ranges as ``pythermalcomfort``; relative humidity is also held to its
physical range 0-100 %). ``pmv_ppd(..., limit_inputs=True)`` raises a ``ValueError`` for a value
outside them when that value is concrete. Inside ``jax.jit``/``jax.vmap`` a traced value cannot
raise: such points get NaN ``pmv``/``ppd`` and ``within_limits`` False instead. The limits concern
the inputs only; unlike ``pythermalcomfort``, a PMV beyond +-2 is never masked, since the home's
grid (15-29 degC, 30-70 %RH) reaches it.

The surface solve is a ``lax.while_loop``, so the PMV supports forward- but not reverse-mode
differentiation.
"""

from __future__ import annotations

from types import MappingProxyType
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

__all__ = [
    "ISO_7730_LIMITS",
    "ComfortResult",
    "InputLimit",
    "comfort_penalty",
    "pmv_grid",
    "pmv_ppd",
]

# Units and conversions (ISO 7730:2005 Annex D code).
WATTS_PER_M2_PER_MET = 58.15  # 1 met of metabolic rate in W/m2.
M2K_PER_W_PER_CLO = 0.155  # 1 clo of clothing insulation in m2.K/W.
CELSIUS_TO_KELVIN = 273.0  # The Annex D code adds 273, not 273.15.

# Water vapour pressure pa = rh * 10 * exp(A - B / (tdb + C)) in Pa (ISO 7730:2005 Annex D code).
VAPOUR_PRESSURE_A = 16.6536
VAPOUR_PRESSURE_B = 4030.183  # K
VAPOUR_PRESSURE_C = 235.0  # degC

# Clothing area factor f_cl (ISO 7730:2005 eq. (4)).
CLOTHING_AREA_BREAKPOINT = 0.078  # m2.K/W, where the two linear pieces meet.
CLOTHING_AREA_SLOPE_LIGHT = 1.29  # f_cl = 1 + 1.29 I_cl below the breakpoint.
CLOTHING_AREA_INTERCEPT_HEAVY = 1.05  # f_cl = 1.05 + 0.645 I_cl above it.
CLOTHING_AREA_SLOPE_HEAVY = 0.645

# Convective heat transfer coefficient h_c in W/(m2.K) (ISO 7730:2005 eq. (3)).
FORCED_CONVECTION_COEFFICIENT = 12.1  # h_c = 12.1 sqrt(v_ar).
NATURAL_CONVECTION_COEFFICIENT = 2.38  # h_c = 2.38 |t_cl - t_a|^0.25.

# Clothing surface temperature solve (ISO 7730:2005 eq. (2) and the Annex D code).
SKIN_TEMPERATURE_INTERCEPT = 35.7  # degC, t_sk = 35.7 - 0.028 (M - W), written 308.7 K below.
SKIN_TEMPERATURE_SLOPE = 0.028  # K per W/m2 of internal heat production.
RADIATION_COEFFICIENT = 3.96  # W/(m2.K4) x 1e8: Stefan-Boltzmann x emissivity x radiating area.
INITIAL_GUESS_SKIN = 35.5  # degC, first guess of t_cl: t_a + (35.5 - t_a) / (3.5 I_cl + 0.1).
INITIAL_GUESS_SCALE = 3.5
INITIAL_GUESS_OFFSET = 0.1
CONVERGENCE_TOLERANCE = 0.00015  # Stop when successive t_cl/100 differ by less (Annex D EPS).
MAX_ITERATIONS = 150  # Safety cap, as in pythermalcomfort; unconverged points give NaN.

# Heat losses in W/m2 (ISO 7730:2005 eq. (1)).
SKIN_DIFFUSION_COEFFICIENT = 3.05e-3  # 3.05e-3 (5733 - 6.99 (M - W) - pa).
SKIN_DIFFUSION_PRESSURE = 5733.0  # Pa
SKIN_DIFFUSION_SLOPE = 6.99  # Pa per W/m2
SWEATING_COEFFICIENT = 0.42  # 0.42 ((M - W) - 58.15), only when positive.
LATENT_RESPIRATION_COEFFICIENT = 1.7e-5  # 1.7e-5 M (5867 - pa).
LATENT_RESPIRATION_PRESSURE = 5867.0  # Pa
DRY_RESPIRATION_COEFFICIENT = 0.0014  # 0.0014 M (34 - t_a).
EXHALED_AIR_TEMPERATURE = 34.0  # degC

# Thermal sensation transfer coefficient 0.303 exp(-0.036 M) + 0.028 (ISO 7730:2005 eq. (1)).
SENSATION_SCALE = 0.303
SENSATION_DECAY = 0.036  # m2/W
SENSATION_OFFSET = 0.028

# PPD = 100 - 95 exp(-0.03353 PMV^4 - 0.2179 PMV^2) in % (ISO 7730:2005 eq. (5)).
PPD_SCALE = 95.0
PPD_QUARTIC = 0.03353
PPD_QUADRATIC = 0.2179

# Comfort penalty of a `continue` step (SPEC section 2): -1 up to |PMV| = 1, -2 up to 1.5, else -3.
PENALTY_TIERS = ((1.0, -1.0), (1.5, -2.0))  # (largest |PMV|, penalty) outside the comfort band.
PENALTY_BEYOND_TIERS = -3.0


class ComfortResult(NamedTuple):
    """PMV (dimensionless), PPD (%) and whether each point lies inside ISO 7730's input limits."""

    pmv: jax.Array
    ppd: jax.Array
    within_limits: jax.Array


class InputLimit(NamedTuple):
    """An applicability range [low, high] of one input, with its unit and where it comes from."""

    low: float
    high: float
    unit: str
    source: str


ISO_7730_LIMITS: MappingProxyType[str, InputLimit] = MappingProxyType(
    {
        # ISO 7730:2005 Clause 4, applied as pythermalcomfort 4.8 does (bounds inclusive).
        "tdb": InputLimit(10.0, 30.0, "°C", "ISO 7730's range"),
        "tr": InputLimit(10.0, 40.0, "°C", "ISO 7730's range"),
        "vr": InputLimit(0.0, 1.0, "m/s", "ISO 7730's range"),
        # Not in ISO 7730: relative humidity beyond 0-100 % has no physical meaning.
        "rh": InputLimit(0.0, 100.0, "%", "the physical range"),
        "met": InputLimit(0.8, 4.0, "met", "ISO 7730's range"),
        "clo": InputLimit(0.0, 2.0, "clo", "ISO 7730's range"),
        "pa": InputLimit(0.0, 2700.0, "Pa", "ISO 7730's range"),
    }
)

_LIMITS_HINT = "(pass limit_inputs=False to compute anyway)"


def _as_float_array(value) -> jax.Array:
    """``value`` as a JAX array of the default float dtype (float32 unless x64 is enabled)."""
    array = jnp.asarray(value)
    return array.astype(jnp.result_type(array, float))


def _is_traced(value) -> bool:
    """True when ``value`` is abstract (inside jit/vmap/grad), so it cannot be inspected."""
    return isinstance(value, jax.core.Tracer)


def _shown(value) -> str:
    """A float for a message: float32 noise rounded away, so 4.1 reads 4.1 (not 4.0999999)."""
    return repr(round(float(value), 6))


def _vapour_pressure(tdb: jax.Array, rh: jax.Array) -> jax.Array:
    """Partial water vapour pressure in Pa at air temperature ``tdb`` (degC) and ``rh`` (%)."""
    return rh * 10.0 * jnp.exp(VAPOUR_PRESSURE_A - VAPOUR_PRESSURE_B / (tdb + VAPOUR_PRESSURE_C))


def _limit_values(tdb, tr, vr, rh, met, clo) -> dict[str, jax.Array]:
    """The value checked against each entry of ``ISO_7730_LIMITS``."""
    return {
        "tdb": tdb,
        "tr": tr,
        "vr": vr,
        "rh": rh,
        "met": met,
        "clo": clo,
        "pa": _vapour_pressure(tdb, rh),
    }


def _violation_message(name: str, values: dict[str, jax.Array], inside: np.ndarray) -> str:
    """Describe the first element of ``values[name]`` that lies outside its limit."""
    limit = ISO_7730_LIMITS[name]
    index = tuple(int(i) for i in np.argwhere(~inside)[0])
    allowed = f"{limit.source} {limit.low:g}–{limit.high:g} {limit.unit} {_LIMITS_HINT}"
    if name == "pa":
        tdb, rh = np.broadcast_arrays(np.asarray(values["tdb"]), np.asarray(values["rh"]))
        pa = np.broadcast_to(np.asarray(values["pa"]), tdb.shape)[index]
        return (
            f"rh = {_shown(rh[index])} % at tdb = {_shown(tdb[index])} °C gives a water vapour "
            f"pressure of {float(pa):.0f} Pa, outside {allowed}"
        )
    value = np.asarray(values[name])[index]
    return f"{name} = {_shown(value)} {limit.unit} is outside {allowed}"


def _check_limits(values: dict[str, jax.Array], raise_on_violation: bool) -> jax.Array:
    """Elementwise "all inputs inside their limits"; raise for a concrete violation if asked."""
    within = jnp.asarray(True)
    for name, limit in ISO_7730_LIMITS.items():
        inside = (values[name] >= limit.low) & (values[name] <= limit.high)
        if raise_on_violation and not _is_traced(inside) and not bool(jnp.all(inside)):
            raise ValueError(_violation_message(name, values, np.asarray(inside)))
        within = within & inside
    return within


class _SurfaceTemperatureState(NamedTuple):
    """Iterates of the Annex D solve, both in hundreds of kelvin (t_cl / 100)."""

    previous: jax.Array
    current: jax.Array
    iteration: jax.Array


def _convection_coefficient(surface_k100, air_k, forced):
    """h_c in W/(m2.K): the larger of forced and natural convection (ISO 7730 eq. (3))."""
    natural = NATURAL_CONVECTION_COEFFICIENT * jnp.abs(100.0 * surface_k100 - air_k) ** 0.25
    return jnp.maximum(forced, natural)


@jax.jit
def _fanger_pmv(tdb, tr, vr, rh, met, clo, wme):
    """PMV from the ISO 7730:2005 Annex D algorithm; NaN where the surface solve fails."""
    vapour_pressure = _vapour_pressure(tdb, rh)  # Pa
    insulation = M2K_PER_W_PER_CLO * clo  # m2.K/W
    metabolic = WATTS_PER_M2_PER_MET * met  # W/m2
    internal_heat = metabolic - WATTS_PER_M2_PER_MET * wme  # M - W, W/m2
    area_factor = jnp.where(
        insulation <= CLOTHING_AREA_BREAKPOINT,
        1.0 + CLOTHING_AREA_SLOPE_LIGHT * insulation,
        CLOTHING_AREA_INTERCEPT_HEAVY + CLOTHING_AREA_SLOPE_HEAVY * insulation,
    )
    forced = FORCED_CONVECTION_COEFFICIENT * jnp.sqrt(vr)
    air_k = tdb + CELSIUS_TO_KELVIN
    radiant_k = tr + CELSIUS_TO_KELVIN

    # t_cl solves t_cl = t_sk - I_cl [radiation(t_cl) + f_cl h_c(t_cl) (t_cl - t_a)], in t_cl / 100.
    resistance = insulation * area_factor
    radiation = RADIATION_COEFFICIENT * resistance
    skin_k100 = (
        CELSIUS_TO_KELVIN + SKIN_TEMPERATURE_INTERCEPT - SKIN_TEMPERATURE_SLOPE * internal_heat
    ) + radiation * (radiant_k / 100.0) ** 4

    def next_surface(surface_k100):
        convection = _convection_coefficient(surface_k100, air_k, forced)
        numerator = skin_k100 + resistance * air_k * convection - radiation * surface_k100**4
        return numerator / (100.0 + 100.0 * resistance * convection)

    def not_converged(state):
        return jnp.abs(state.current - state.previous) > CONVERGENCE_TOLERANCE

    def keep_going(state):
        return jnp.any(not_converged(state)) & (state.iteration < MAX_ITERATIONS)

    def damped_step(state):
        active = not_converged(state)
        previous = jnp.where(active, (state.previous + state.current) / 2.0, state.previous)
        current = jnp.where(active, next_surface(previous), state.current)
        return _SurfaceTemperatureState(previous, current, state.iteration + 1)

    first_guess_k = air_k + (INITIAL_GUESS_SKIN - tdb) / (
        INITIAL_GUESS_SCALE * insulation + INITIAL_GUESS_OFFSET
    )
    shape = jnp.broadcast_shapes(*(jnp.shape(x) for x in (tdb, tr, vr, rh, met, clo, wme)))
    start = _SurfaceTemperatureState(
        previous=jnp.broadcast_to(first_guess_k / 50.0, shape),  # Annex D starts XF at TCLA / 50.
        current=jnp.broadcast_to(first_guess_k / 100.0, shape),
        iteration=jnp.asarray(0),
    )
    solved = lax.while_loop(keep_going, damped_step, start)
    surface_k100 = jnp.where(not_converged(solved), jnp.nan, solved.current)

    convection = _convection_coefficient(solved.previous, air_k, forced)
    surface_c = 100.0 * surface_k100 - CELSIUS_TO_KELVIN
    skin_diffusion = SKIN_DIFFUSION_COEFFICIENT * (
        SKIN_DIFFUSION_PRESSURE - SKIN_DIFFUSION_SLOPE * internal_heat - vapour_pressure
    )
    sweating = jnp.maximum(SWEATING_COEFFICIENT * (internal_heat - WATTS_PER_M2_PER_MET), 0.0)
    latent_respiration = (
        LATENT_RESPIRATION_COEFFICIENT * metabolic * (LATENT_RESPIRATION_PRESSURE - vapour_pressure)
    )
    dry_respiration = DRY_RESPIRATION_COEFFICIENT * metabolic * (EXHALED_AIR_TEMPERATURE - tdb)
    radiation_loss = (
        RADIATION_COEFFICIENT * area_factor * (surface_k100**4 - (radiant_k / 100.0) ** 4)
    )
    convection_loss = area_factor * convection * (surface_c - tdb)
    sensation = SENSATION_SCALE * jnp.exp(-SENSATION_DECAY * metabolic) + SENSATION_OFFSET
    return sensation * (
        internal_heat
        - skin_diffusion
        - sweating
        - latent_respiration
        - dry_respiration
        - radiation_loss
        - convection_loss
    )


def _ppd(pmv: jax.Array) -> jax.Array:
    """Predicted percentage of dissatisfied (%) from PMV (ISO 7730:2005 eq. (5))."""
    return 100.0 - PPD_SCALE * jnp.exp(-PPD_QUARTIC * pmv**4 - PPD_QUADRATIC * pmv**2)


def pmv_ppd(tdb, tr, vr, rh, met, clo, wme=0.0, limit_inputs: bool = True) -> ComfortResult:
    """Fanger's PMV and PPD (ISO 7730:2005), broadcasting over all inputs.

    Args:
        tdb: air temperature, °C.
        tr: mean radiant temperature, °C.
        vr: relative air speed, m/s (used as given: no correction for the activity's own motion).
        rh: relative humidity, %.
        met: metabolic rate, met (1 met = 58.15 W/m2).
        clo: intrinsic clothing insulation, clo (1 clo = 0.155 m2.K/W).
        wme: external work, met.
        limit_inputs: a Python bool. True: a concrete input outside ``ISO_7730_LIMITS`` raises
            ``ValueError``; a traced one (inside jit/vmap) gives NaN pmv/ppd at that point. False:
            compute wherever the formulas are defined (NaN elsewhere, e.g. for vr < 0).

    Returns:
        ``ComfortResult(pmv, ppd, within_limits)``, each of the broadcast shape of the inputs;
        ``within_limits`` reports the input check whatever ``limit_inputs`` is.
    """
    if not isinstance(limit_inputs, bool):
        raise TypeError(f"limit_inputs = {limit_inputs!r} must be a Python bool (True or False)")
    tdb, tr, vr, rh, met, clo, wme = map(_as_float_array, (tdb, tr, vr, rh, met, clo, wme))
    within_limits = _check_limits(_limit_values(tdb, tr, vr, rh, met, clo), limit_inputs)
    pmv = _fanger_pmv(tdb, tr, vr, rh, met, clo, wme)
    within_limits = jnp.broadcast_to(within_limits, pmv.shape)
    if limit_inputs:
        pmv = jnp.where(within_limits, pmv, jnp.nan)
    return ComfortResult(pmv=pmv, ppd=_ppd(pmv), within_limits=within_limits)


def comfort_penalty(pmv, band) -> jax.Array:
    """Comfort penalty of a `continue` step: 0 if |PMV| <= band, -1 if <= 1, -2 if <= 1.5, else -3.

    ``band`` is the comfort half-width d in PMV units (the paper's 0.25 or 0.50); NaN PMV gives NaN.
    """
    pmv, band = _as_float_array(pmv), _as_float_array(band)
    band_ok = jnp.isfinite(band) & (band > 0)
    if not _is_traced(band_ok) and not bool(jnp.all(band_ok)):
        bad_band = np.asarray(band)[~np.asarray(band_ok)].flat[0]
        raise ValueError(f"band = {_shown(bad_band)} must be a positive, finite PMV half-width")
    magnitude = jnp.abs(pmv)
    penalty = jnp.full(jnp.broadcast_shapes(pmv.shape, band.shape), PENALTY_BEYOND_TIERS, pmv.dtype)
    for largest_magnitude, tier_penalty in reversed(PENALTY_TIERS):
        penalty = jnp.where(magnitude <= largest_magnitude, tier_penalty, penalty)
    penalty = jnp.where(magnitude <= band, 0.0, penalty)
    return jnp.where(jnp.isnan(pmv), jnp.nan, penalty)


def pmv_grid(temperatures, humidities, met, clo, tr, vr, wme=0.0) -> jax.Array:
    """PMV tabulated over activities x temperatures x humidities, shape (len(met), len(T), len(H)).

    Args:
        temperatures: 1-D air temperatures, °C (the air and only the air: tr stays fixed).
        humidities: 1-D relative humidities, %.
        met: 1-D metabolic rate of each activity, met.
        clo, tr, vr, wme: scalars, in clo, °C, m/s and met (see ``pmv_ppd``).

    Computed with ``limit_inputs=False`` (the home's grid extends past ISO 7730's limits). Raises
    ``ValueError`` if a grid point is not finite, unless that happens under tracing (then NaN).
    """
    axes = {"temperatures": temperatures, "humidities": humidities, "met": met}
    axes = {name: _as_float_array(value) for name, value in axes.items()}
    for name, value in axes.items():
        if value.ndim != 1 or value.shape[0] == 0:
            raise ValueError(f"{name} has shape {value.shape}; a non-empty 1-D array is required")
    scalars = {"clo": clo, "tr": tr, "vr": vr, "wme": wme}
    scalars = {name: _as_float_array(value) for name, value in scalars.items()}
    for name, value in scalars.items():
        if value.ndim != 0:
            raise ValueError(f"{name} has shape {value.shape}; a scalar is required")
    grid = pmv_ppd(
        tdb=axes["temperatures"][None, :, None],
        tr=scalars["tr"],
        vr=scalars["vr"],
        rh=axes["humidities"][None, None, :],
        met=axes["met"][:, None, None],
        clo=scalars["clo"],
        wme=scalars["wme"],
        limit_inputs=False,
    ).pmv
    finite = jnp.isfinite(grid)
    if not _is_traced(finite) and not bool(jnp.all(finite)):
        k, t, h = (int(i) for i in np.argwhere(~np.asarray(finite))[0])
        raise ValueError(
            f"PMV is not finite at met = {_shown(axes['met'][k])}, "
            f"temperature = {_shown(axes['temperatures'][t])} °C, "
            f"humidity = {_shown(axes['humidities'][h])} % (clo = {_shown(scalars['clo'])}, "
            f"tr = {_shown(scalars['tr'])} °C, vr = {_shown(scalars['vr'])} m/s, "
            f"wme = {_shown(scalars['wme'])} met); check that every input is physical"
        )
    return grid
