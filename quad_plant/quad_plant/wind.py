"""Dryden gust generator, MIL-F-8785C low-altitude form (ROS-free, numpy/scipy only).

Sources and conventions (see also ``/work/shared/notes/dryden.md``):

* Spectra, forming filters and low-altitude scale lengths / intensities: MIL-F-8785C,
  "Flying Qualities of Piloted Airplanes" (1980), section 3.7 (atmospheric disturbances,
  Dryden form), the specification option of Simulink's Dryden turbulence blocks, whose
  defaults the project follows for the paper's "Dryden wind gust model [47]" (Akhtar et
  al. 2024, Section IV; the paper names no implementation).  The MIL-HDBK-1797 variant
  (different v/w filter, L_u = 2 L_v, 2 L_w = h) is *not* used here; mixing the two
  doubles a scale length silently.
* Frozen turbulence (Taylor): the spatial field is advected past the vehicle at the
  airspeed V, so the temporal frequency is omega = V * Omega and the time constant of
  each axis is tau = L / V.
* One-sided spatial spectra (they integrate to sigma^2 over 0 <= Omega < inf)::

      Phi_u(Omega) = sigma_u^2 (2 L_u / pi) / (1 + (L_u Omega)^2)
      Phi_v(Omega) = sigma_v^2 (L_v / pi) (1 + 3 (L_v Omega)^2) / (1 + (L_v Omega)^2)^2
      Phi_w: as Phi_v with L_w, sigma_w

* Forming filters (temporal)::

      H_u(s) = sigma_u sqrt(2 L_u / (pi V)) / (1 + (L_u / V) s)
      H_v(s) = sigma_v sqrt(L_v / (pi V)) (1 + sqrt(3) (L_v / V) s) / (1 + (L_v / V) s)^2
      H_w(s): as H_v with L_w, sigma_w

  driven by white noise of *two-sided PSD pi* (then the output variance is sigma^2; unit
  PSD would give sigma^2 / pi, the classic bug).

* Discretisation: the white noise is realised as samples w_k ~ N(0, pi / dt) held over each
  step (zero-order hold), and each filter is discretised *exactly* for that held input
  (ZOH).  The ZOH transfer functions are written in closed form below (they agree with
  ``scipy.signal.cont2discrete(..., method='zoh')``, which the tests check).  With
  x = dt / tau, q = exp(-x), c = sqrt(3)::

      u:    H_u(z) = K_u (1 - q) z^-1 / (1 - q z^-1)
      v, w: H(z)   = K [(1 - q - (1 - c) x q) z^-1 + q (q - 1 + (1 - c) x) z^-2]
                       / (1 - 2 q z^-1 + q^2 z^-2)

  with K the DC gain of the continuous filter.  The discrete sequence is exactly the
  continuous filter's output, sampled, for the *held* input; compared with the ideal
  continuous process its variance is sigma^2 (1 - O(x^2)) (for u exactly
  sigma^2 * 2 tanh(x/2) / x; ``stationary_variance`` gives the exact value, below 1e-6 off
  at 200 Hz with the light-turbulence defaults) and its PSD at f << 1/dt is higher by about
  (2 pi f dt)^2 / 12 (0.02 % at 1.5 Hz and 200 Hz).  The exact AR(1) form of dryden.md
  (noise gain sigma sqrt(1 - q^2)) would make the u variance exact as well; the ZOH form
  is used for all three axes so that they follow one rule.

Frames: the gust components u (along the mean wind, i.e. positive *downwind*), v
(lateral) and w (vertical, positive *up*) form a right-handed frame with v = w x u, i.e. v
points 90 deg to the *left* of the downwind direction seen from above.  The world frame is
ENU (x east, y north, z up).  ``azimuth_rad`` is the meteorological direction the wind
blows FROM, measured clockwise from north; the downwind unit vector is therefore
(-sin az, -cos az, 0) in ENU: wind from azimuth 0 (a north wind) blows toward -y (south),
wind from azimuth 90 deg (an east wind) blows toward -x (west).

Hovering: as V -> 0 the gust bandwidth V / L -> 0 and the filters degenerate, so the
airspeed must be > 0.  The caller substitutes a floor, e.g. the mean wind speed W20 (the
project's default advects the field at V = W20), and documents it.

Only the *turbulence* is generated here; a mean wind (and its shear profile) is a separate,
deterministic term, as in Simulink.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import solve_discrete_lyapunov

from quad_msgs_py.jit import kernel

FT = 0.3048          # m per international foot
KT = 0.514444        # m/s per knot (1852 m / 3600 s, rounded as in dryden.md)

#: Lower bound of the low-altitude model's altitude (MIL-F-8785C: h floored at 10 ft).
LOW_ALTITUDE_FLOOR_FT = 10.0
#: Upper bound of the low-altitude formulas (above this the medium/high-altitude model, not
#: implemented here, applies; at exactly 1000 ft the two agree: L_u = L_v = L_w = 1000 ft).
LOW_ALTITUDE_CEILING_FT = 1000.0

AXES = ('u', 'v', 'w')
_SQRT3 = math.sqrt(3.0)

#: The filter state of a gust as `gust_step` takes it: the transposed-direct-form-II
#: states z of u (one), v and w (two each), in this order.
FILTER_STATE_SIZE = 5


@kernel
def gust_step(normals, offset, filter_state, constants, wind):
    """One step of the three forming filters: writes the gust velocity (east, north, up) of
    the current step into wind (3,) and advances filter_state by one dt; normals[offset],
    normals[offset + 1], normals[offset + 2] drive u, v, w. constants: b1, a1 of u; b1,
    a1, b2, a2 of v and of w; sigma_u, sigma_v, sigma_w; the downwind and the lateral unit
    vector's east and north components (DrydenGust._step_constants)."""
    nu, nv, nw = normals[offset], normals[offset + 1], normals[offset + 2]
    bu1, au1, bv1, av1, bv2, av2 = (constants[0], constants[1], constants[2], constants[3],
                                    constants[4], constants[5])
    bw1, aw1, bw2, aw2 = constants[6], constants[7], constants[8], constants[9]
    su, sv, sw = constants[10], constants[11], constants[12]
    de, dn, le, ln = constants[13], constants[14], constants[15], constants[16]
    # Transposed direct form II, the exact operation order of scipy.signal.lfilter.
    yu = filter_state[0]
    filter_state[0] = nu * bu1 - yu * au1
    yv = filter_state[1]
    filter_state[1] = filter_state[2] + nv * bv1 - yv * av1
    filter_state[2] = nv * bv2 - yv * av2
    yw = filter_state[3]
    filter_state[3] = filter_state[4] + nw * bw1 - yw * aw1
    filter_state[4] = nw * bw2 - yw * aw2
    u, v, w = su * yu, sv * yv, sw * yw
    wind[0] = de * u + le * v
    wind[1] = dn * u + ln * v
    wind[2] = w


@dataclass(frozen=True)
class DrydenParams:
    """Dryden scale lengths (m) and rms intensities (m/s), in the u, v, w order."""

    L_u: float
    L_v: float
    L_w: float
    sigma_u: float
    sigma_v: float
    sigma_w: float

    def __post_init__(self) -> None:
        for name in ('L_u', 'L_v', 'L_w', 'sigma_u', 'sigma_v', 'sigma_w'):
            raw = getattr(self, name)
            try:
                value = float(raw)
            except (TypeError, ValueError):
                raise ValueError(f'DrydenParams.{name} must be a number, got {raw!r}') from None
            is_length = name.startswith('L_')
            if not math.isfinite(value) or (value <= 0 if is_length else value < 0):
                what = 'a finite length > 0 m' if is_length else 'a finite intensity >= 0 m/s'
                raise ValueError(f'DrydenParams.{name} must be {what}, got {raw!r}')
            object.__setattr__(self, name, value)

    @property
    def length_scales(self) -> np.ndarray:
        """(L_u, L_v, L_w) in m."""
        return np.array([self.L_u, self.L_v, self.L_w])

    @property
    def sigma(self) -> np.ndarray:
        """(sigma_u, sigma_v, sigma_w) in m/s."""
        return np.array([self.sigma_u, self.sigma_v, self.sigma_w])


def low_altitude_turbulence(altitude_m: float, w20_mps: float) -> DrydenParams:
    """MIL-F-8785C low-altitude Dryden parameters for altitude h and wind speed W20.

    With h in feet (floored at 10 ft, valid up to 1000 ft)::

        L_w = h;            L_u = L_v = h / (0.177 + 0.000823 h)^1.2       (ft)
        sigma_w = 0.1 W20;  sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4

    W20 is the mean wind speed at 20 ft (light turbulence 15 kt, moderate 30 kt, severe
    45 kt); sigma scales linearly with it so any speed unit works inside, and SI is used at
    the boundary: ``altitude_m`` in m (converted with FT), ``w20_mps`` in m/s (callers
    holding knots multiply by KT), the result in m and m/s.

    Check value (MIL-F-8785C / dryden.md): h = 100 ft gives L_u = 505.169 ft and
    sigma_u / sigma_w = 1.715849.

    Altitudes below 10 ft (including the ground and small negative readings) use 10 ft.
    Raises ValueError for a non-finite altitude, an altitude above 1000 ft (the
    medium/high-altitude model is not implemented), or a negative / non-finite W20.
    """
    altitude_m = float(altitude_m)
    w20_mps = float(w20_mps)
    if not math.isfinite(altitude_m):
        raise ValueError(f'altitude_m must be finite, got {altitude_m!r}')
    if not (math.isfinite(w20_mps) and w20_mps >= 0):
        raise ValueError(f'w20_mps must be a finite wind speed >= 0 m/s, got {w20_mps!r}')
    h_ft = max(altitude_m / FT, LOW_ALTITUDE_FLOOR_FT)
    if h_ft > LOW_ALTITUDE_CEILING_FT * (1 + 1e-12):
        raise ValueError(
            f'altitude {altitude_m} m = {h_ft:.1f} ft is above the 1000 ft '
            f'({LOW_ALTITUDE_CEILING_FT * FT} m) limit of the MIL-F-8785C low-altitude model')
    denominator = 0.177 + 0.000823 * h_ft
    length_uv_ft = h_ft / denominator ** 1.2
    length_w_ft = h_ft
    sigma_w = 0.1 * w20_mps
    sigma_uv = sigma_w / denominator ** 0.4
    return DrydenParams(L_u=length_uv_ft * FT, L_v=length_uv_ft * FT, L_w=length_w_ft * FT,
                        sigma_u=sigma_uv, sigma_v=sigma_uv, sigma_w=sigma_w)


def _axis_index(axis: str) -> int:
    try:
        return AXES.index(axis)
    except ValueError:
        raise ValueError(f"axis must be one of 'u', 'v', 'w', got {axis!r}") from None


@dataclass(frozen=True)
class _ZohModel:
    """Exact ZOH model of a unit-DC-gain forming filter in well-conditioned coordinates.

    x+ = Ad x + Bd w, y = C x (w held over the step).  ``b``, ``a`` are the same filter as
    a transfer function in powers of z^-1 (the transposed-direct-form-II coefficients of
    ``scipy.signal.lfilter``), and ``to_tdf2`` maps a state x to that form's state z
    (z0 = C x = y, z1 = C (Ad + a1 I) x: both realisations have the same free response).
    """

    Ad: np.ndarray
    Bd: np.ndarray
    C: np.ndarray
    b: np.ndarray
    a: np.ndarray
    to_tdf2: np.ndarray


def _zoh_first_order(x: float) -> _ZohModel:
    """ZOH model of 1 / (1 + tau s), x = dt / tau: y+ = q y + (1 - q) w, q = e^-x."""
    one_minus_q = -math.expm1(-x)
    q = 1.0 - one_minus_q
    return _ZohModel(Ad=np.array([[q]]), Bd=np.array([[one_minus_q]]), C=np.array([[1.0]]),
                     b=np.array([0.0, one_minus_q]), a=np.array([1.0, -q]),
                     to_tdf2=np.array([[1.0]]))


def _zoh_dryden_lateral(x: float) -> _ZohModel:
    """ZOH model of (1 + sqrt(3) tau s) / (1 + tau s)^2, x = dt / tau.

    Cascade realisation: x2' = (w - x2) / tau, x1' = (x2 - x1) / tau,
    y = (1 - sqrt 3) x1 + sqrt 3 x2, i.e. y = [(1 - c)/(1 + tau s)^2 + c/(1 + tau s)] w.
    Exactly, with q = e^-x: Ad = q [[1, x], [0, 1]], Bd = [1 - q (1 + x), 1 - q]^T, and
    H(z) = [(1 - q - (1 - c) x q) z^-1 + q (q - 1 + (1 - c) x) z^-2] / (1 - q z^-1)^2,
    which is (1 - z^-1) Z{g(k dt)} for the step response
    g(t) = 1 - e^{-t/tau} - (1 - c)(t/tau) e^{-t/tau}.
    """
    q = math.exp(-x)
    q_minus_1 = math.expm1(-x)                       # accurate for small x
    Ad = q * np.array([[1.0, x], [0.0, 1.0]])
    Bd = np.array([[-q_minus_1 - x * q], [-q_minus_1]])
    C = np.array([[1.0 - _SQRT3, _SQRT3]])
    a = np.array([1.0, -2.0 * q, q * q])
    b1 = -q_minus_1 - (1.0 - _SQRT3) * x * q           # = C Bd
    b2 = q * (q_minus_1 + (1.0 - _SQRT3) * x)           # = C (Ad + a1 I) Bd
    to_tdf2 = np.vstack([C, C @ (Ad + a[1] * np.eye(2))])
    return _ZohModel(Ad=Ad, Bd=Bd, C=C, b=np.array([0.0, b1, b2]), a=a, to_tdf2=to_tdf2)


class DrydenGust:
    """MIL-F-8785C Dryden gust velocity, discretised exactly (ZOH), world frame ENU.

    ``step()`` returns the gust at t_k = k dt for k = 0, 1, 2, ... (the k-th call after
    construction or ``reset()``) and advances the filter states by one dt (the kernel
    `gust_step`).  Three standard normals of ``rng`` drive each step; ``sample(n)`` takes
    the same numbers at once and returns exactly what n calls of ``step()`` would.

    Draws: with ``prefetch_steps`` = 0 the normals are drawn from ``rng`` as they are used
    (5 for a reset, 3 a step, 3 n a sample); with N > 0 they are drawn ahead in blocks of at
    least 3 N (the plant's gust: one numpy call per N steps). The stream is the same either
    way (a Generator's standard normals in one call are those of consecutive calls), so
    every number is; only a caller that draws from the same ``rng`` itself between the
    gust's draws must keep the default.

    Start: ``__init__`` and ``reset()`` draw the filter states from the *stationary*
    distribution of the discrete filters (the solution of the discrete Lyapunov equation),
    so the sequence is stationary from step 0: no start-up transient to discard.

    Each axis is computed as sigma * y, where y is the unit-intensity filter output in
    transposed direct form II (the form ``scipy.signal.lfilter`` uses), so the scalar
    ``step()`` and the vectorised ``sample()`` perform the same floating-point operations
    (bit-identical results rely on lfilter's inner loop, y = z0 + b0 x,
    z0 = z1 + x b1 - y a1, z1 = x b2 - y a2; a test checks it against the installed scipy).
    See the module docstring for the equations and the frame/azimuth convention.
    """

    def __init__(self, params: DrydenParams, airspeed_mps: float, dt: float,
                 rng: np.random.Generator, azimuth_rad: float = 0.0,
                 prefetch_steps: int = 0) -> None:
        if not isinstance(params, DrydenParams):
            raise TypeError(f'params must be a DrydenParams, got {type(params).__name__}')
        airspeed_mps = float(airspeed_mps)
        dt = float(dt)
        azimuth_rad = float(azimuth_rad)
        if not (math.isfinite(airspeed_mps) and airspeed_mps > 0):
            raise ValueError(
                f'airspeed_mps must be finite and > 0 (the gust bandwidth is V / L; when '
                f'hovering substitute a floor such as W20), got {airspeed_mps!r}')
        if not (math.isfinite(dt) and dt > 0):
            raise ValueError(f'dt must be a finite time step > 0 s, got {dt!r}')
        if not isinstance(rng, np.random.Generator):
            raise TypeError('rng must be a numpy.random.Generator (e.g. numpy.random.default_rng'
                            f'(seed)), got {type(rng).__name__}')
        if not math.isfinite(azimuth_rad):
            raise ValueError(f'azimuth_rad must be finite, got {azimuth_rad!r}')
        if isinstance(prefetch_steps, bool) or not isinstance(prefetch_steps, int) \
                or prefetch_steps < 0:
            raise ValueError(f'prefetch_steps must be an integer >= 0, got {prefetch_steps!r}')

        self._params = params
        self._airspeed_mps = airspeed_mps
        self._dt = dt
        self._azimuth_rad = azimuth_rad
        self._rng = rng
        # The normals drawn from rng ahead of use (class docstring) and the next one's index.
        self._prefetch = 3 * prefetch_steps
        self._normals = np.empty(0)
        self._cursor = 0

        self._sigma = params.sigma
        self._length = params.length_scales
        self._tau = self._length / airspeed_mps          # time constants L / V (s)
        # DC gains of the unit-intensity continuous filters (H with sigma = 1).
        self._dc_gain = np.array([math.sqrt(2.0 * self._tau[0] / math.pi),
                                  math.sqrt(self._tau[1] / math.pi),
                                  math.sqrt(self._tau[2] / math.pi)])
        # Held white noise of two-sided PSD pi: w_k = sqrt(pi / dt) n_k, n_k ~ N(0, 1).
        noise_gain = math.sqrt(math.pi / dt)
        self._filters: list[tuple[np.ndarray, np.ndarray]] = []
        self._state_factor: list[np.ndarray] = []
        self._stationary_variance = np.empty(3)
        for index in range(3):
            x = dt / self._tau[index]
            model = _zoh_first_order(x) if index == 0 else _zoh_dryden_lateral(x)
            gain = self._dc_gain[index] * noise_gain
            self._filters.append((model.b * gain, model.a))
            # Stationary covariance of the well-conditioned state: P = Ad P Ad' + g^2 Bd Bd'.
            # (Solved for the lfilter state directly it loses accuracy like eps / x^3.)
            P = solve_discrete_lyapunov(model.Ad, gain ** 2 * (model.Bd @ model.Bd.T))
            P = 0.5 * (P + P.T)
            eigenvalues, eigenvectors = np.linalg.eigh(P)
            sqrt_P = eigenvectors * np.sqrt(np.clip(eigenvalues, 0.0, None))
            # reset(): x = sqrt_P n, n ~ N(0, I), then z = to_tdf2 x.
            self._state_factor.append(model.to_tdf2 @ sqrt_P)
            self._stationary_variance[index] = (self._sigma[index] ** 2
                                                * (model.C @ P @ model.C.T).item())

        # Rotation (u, v, w) -> ENU.  Downwind unit vector d = (-sin az, -cos az, 0);
        # lateral l = z_up x d = (cos az, -sin az, 0); w is up.
        s, c = math.sin(azimuth_rad), math.cos(azimuth_rad)
        self._downwind = (-s, -c)
        self._lateral = (c, -s)
        self._rotation = np.array([[-s, c, 0.0],
                                   [-c, -s, 0.0],
                                   [0.0, 0.0, 1.0]])   # columns: u, v, w directions in ENU
        # gust_step's constants: b1, a1 of u; b1, a1, b2, a2 of v and of w; sigma; the rotation.
        (bu, au), (bv, av), (bw, aw) = self._filters
        self._step_constants = np.array([bu[1], au[1], bv[1], av[1], bv[2], av[2],
                                         bw[1], aw[1], bw[2], aw[2], *self._sigma,
                                         *self._downwind, *self._lateral])
        self._filter_state = np.zeros(FILTER_STATE_SIZE)
        self.reset()

    # -- state ----------------------------------------------------------------------------
    def reset(self) -> None:
        """Redraw the filter states from their stationary distribution (5 normals from rng)."""
        offset = self._take(5)
        draws = self._normals[offset:offset + 5]
        z_u = float((self._state_factor[0] @ draws[0:1])[0])
        zv = self._state_factor[1] @ draws[1:3]
        zw = self._state_factor[2] @ draws[3:5]
        self._filter_state[:] = (z_u, float(zv[0]), float(zv[1]), float(zw[0]), float(zw[1]))

    def step(self) -> np.ndarray:
        """Gust velocity (east, north, up) in m/s at the current step; advance one dt."""
        wind = np.empty(3)
        gust_step(*self.next_step_inputs(), wind)
        return wind

    def step_values(self) -> tuple:
        """As `step`, as a tuple of three Python floats (the same numbers)."""
        return tuple(self.step().tolist())

    def next_step_inputs(self) -> tuple:
        """(normals, offset, filter_state, constants): the first arguments of `gust_step`
        for the next step, its three normals now taken; for a kernel that advances the gust
        itself (the plant's), and for `step`."""
        offset = self._take(3)
        return self._normals, offset, self._filter_state, self._step_constants

    def _take(self, count: int) -> int:
        """The index in self._normals of the next `count` normals of rng's stream, which are
        now taken (drawn from rng first if need be; class docstring)."""
        start = self._cursor
        stop = start + count
        if stop > self._normals.size:
            rest = self._normals[start:]
            fresh = self._rng.standard_normal(max(count - rest.size, self._prefetch))
            self._normals = np.concatenate((rest, fresh)) if rest.size else fresh
            start, stop = 0, count
        self._cursor = stop
        return start

    def sample(self, n: int) -> np.ndarray:
        """The next n gust velocities, shape (n, 3): exactly the values of n ``step()`` calls."""
        n = int(n)
        if n < 0:
            raise ValueError(f'n must be >= 0, got {n}')
        if n == 0:
            # Not just a shortcut: scipy.signal.lfilter(..., zi=...) on an empty input
            # returns an uninitialised final state (scipy 1.17).
            return np.empty((0, 3))
        from scipy.signal import lfilter   # (here: scipy.signal costs 0.7 s to import)
        offset = self._take(3 * n)
        normals = self._normals[offset:offset + 3 * n].reshape(n, 3)
        (bu, au), (bv, av), (bw, aw) = self._filters
        z = self._filter_state
        yu, zu = lfilter(bu, au, normals[:, 0], zi=z[0:1].copy())
        yv, zv = lfilter(bv, av, normals[:, 1], zi=z[1:3].copy())
        yw, zw = lfilter(bw, aw, normals[:, 2], zi=z[3:5].copy())
        z[:] = (float(zu[0]), float(zv[0]), float(zv[1]), float(zw[0]), float(zw[1]))
        su, sv, sw = self._sigma.tolist()
        u, v, w = su * yu, sv * yv, sw * yw
        (de, dn), (le, ln) = self._downwind, self._lateral
        out = np.empty((n, 3))
        out[:, 0] = de * u + le * v
        out[:, 1] = dn * u + ln * v
        out[:, 2] = w
        return out

    # -- description ----------------------------------------------------------------------
    @property
    def params(self) -> DrydenParams:
        """The Dryden parameters the filters were built from."""
        return self._params

    @property
    def airspeed_mps(self) -> float:
        """Advection speed V of the frozen turbulence field, m/s."""
        return self._airspeed_mps

    @property
    def dt(self) -> float:
        """Time step of step(), s."""
        return self._dt

    @property
    def azimuth_rad(self) -> float:
        """Direction the mean wind blows FROM, clockwise from north, rad."""
        return self._azimuth_rad

    @property
    def sigma(self) -> np.ndarray:
        """rms intensities (sigma_u, sigma_v, sigma_w), m/s."""
        return self._sigma.copy()

    @property
    def length_scales(self) -> np.ndarray:
        """Scale lengths (L_u, L_v, L_w), m."""
        return self._length.copy()

    @property
    def time_constants(self) -> np.ndarray:
        """Correlation time constants L / V per axis (u, v, w), s."""
        return self._tau.copy()

    @property
    def stationary_variance(self) -> np.ndarray:
        """Exact variance of the generated discrete sequence per axis (u, v, w), (m/s)^2.

        Equals sigma^2 (1 - O((dt V / L)^2)); the difference from sigma^2 is the effect of
        holding the driving noise over each step.
        """
        return self._stationary_variance.copy()

    @property
    def rotation(self) -> np.ndarray:
        """3x3 matrix mapping (u, v, w) to ENU: its columns are the u, v, w directions."""
        return self._rotation.copy()

    def autocorrelation(self, axis: str, tau: np.ndarray) -> np.ndarray:
        """Theoretical autocorrelation R(tau) of the continuous gust component (m/s)^2.

        R_u(tau) = sigma_u^2 exp(-V |tau| / L_u);
        R_v(tau) = sigma_v^2 exp(-V |tau| / L_v) (1 - V |tau| / (2 L_v)); R_w likewise.
        """
        index = _axis_index(axis)
        r = np.abs(np.asarray(tau, dtype=float)) / self._tau[index]
        variance = self._sigma[index] ** 2
        if index == 0:
            return variance * np.exp(-r)
        return variance * np.exp(-r) * (1.0 - 0.5 * r)

    def psd_one_sided(self, axis: str, f_hz: np.ndarray) -> np.ndarray:
        """Theoretical one-sided PSD per Hz, 2 pi |H(j 2 pi f)|^2, (m/s)^2 / Hz.

        The factor 2 pi = 2 (one-sided) x pi (the driving noise's two-sided PSD); it
        integrates to sigma^2 over 0 <= f < inf and equals Phi(2 pi f / V) * 2 pi / V in
        terms of the MIL-F-8785C spatial spectrum.
        """
        index = _axis_index(axis)
        wt2 = (2.0 * math.pi * np.asarray(f_hz, dtype=float) * self._tau[index]) ** 2
        gain2 = (self._sigma[index] * self._dc_gain[index]) ** 2
        if index == 0:
            magnitude2 = gain2 / (1.0 + wt2)
        else:
            magnitude2 = gain2 * (1.0 + 3.0 * wt2) / (1.0 + wt2) ** 2
        return 2.0 * math.pi * magnitude2

    def __repr__(self) -> str:
        return (f'DrydenGust(sigma={self._sigma.round(4).tolist()} m/s, '
                f'L={self._length.round(3).tolist()} m, V={self.airspeed_mps} m/s, '
                f'dt={self.dt} s, azimuth={math.degrees(self.azimuth_rad):.1f} deg)')


def warm_kernels() -> None:
    """Compile (or load) this module's kernel for the argument types the gust uses."""
    gust_step(np.zeros(3), 0, np.zeros(FILTER_STATE_SIZE), np.zeros(17), np.empty(3))
