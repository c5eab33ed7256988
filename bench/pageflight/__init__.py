"""pageflight: an independent implementation of docs/baseline-model.md and flight-format.md.

Written from the two pages (and the paper's Section IV) alone, as an outside lab would: it
imports nothing from ``datas`` and shares no code with the project's simulator. Its files are
"a flight made by another program" for testing ``datas diagnose``.

Use: ``write_page_flight(path, lengths=(15, 30, 45), minutes=5.0, seed=3, effects={...})`` or
``python -m bench.pageflight OUT.mcap --lengths 15 30 45 --minutes 5 --seed 3
--effect vertical_gusts:sigma_w=0.8,L_w=20``; the page's Flight 9 table is checked by
``python -m bench.pageflight.validate --lengths 45 30 15 --seeds 8``.

Choices where the page leaves latitude
--------------------------------------
Dynamics
  - State 6(n-1) + 13: free-node positions and velocities; the CG's inertial position and
    INERTIAL velocity (not body-frame u, v, w); a body-to-inertial unit QUATERNION
    (renormalised after every step) instead of Euler angles; body rates p, q, r with Euler's
    equations (Ixx = Iyy, Izz). Translation m_e dv/dt = F (isotropic added mass).
  - Every body offset (r_B = r_D, r_T, antenna) lies on the body z axis, so only that axis of
    the rotation is used for points; moments are taken in the inertial frame and rotated in.
  - Element tension EA eps + BA eps_dot while eps > 0, 0 when slack, and clipped at 0 when the
    dashpot term would make a taut element push (a line cannot push).
  - Element drag uses the element's current (stretched) length l; the upper half of the top
    element's drag acts on the aerostat at the confluence point (node n belongs to the rigid
    body); node 0's half is lost at the winch. Node n carries no tether mass.
  - Drag at r_D: V_rel = (U(z_D) + u') e_u + v' e_v + w' z - (v_CG + omega x r_D), with z_D the
    height of r_D itself (mean profile) and u', v', w' functions of time only.
  - Lateral force: the CG's inertial y enters a ring buffer at 20 Hz (every 0.05 s), its RMS
    about the buffer mean over the trailing 60 s (all samples so far before 60 s) gives
    Y_amp = sqrt(2) y_rms; the amplitude gain * min(F_0, F_max) is refreshed at those 20 Hz
    instants and held between them; sin(omega_n t) with t from the segment's static start;
    U(z_a) with z_a the CG height of the static equilibrium; applied along inertial y at r_D
    (so it also gives a moment).
  - Integrator: classical RK4 at a fixed step 0.6 x the stable limit computed for each
    segment from the eigenvalues of a central-difference Jacobian at its static equilibrium
    (8.55e-5, 6.38e-4, 9.17e-4 s at 15, 30, 45 m for Flight 9), rounded down so an integer
    number of steps fills 0.01 s.
  - Static start: a shooting solution from the aerostat down (force and moment balance of the
    aerostat, then node by node), shifted to put node 0 on the winch and iterated for the
    height-dependent drags; residual acceleration ~1e-8 m/s^2.
Wind
  - u', v' (and w' of ``vertical_gusts``) by a random-phase cosine series: deterministic
    amplitudes sqrt(2 S(f_k) df), uniform phases, f_k = k / P with P a power of two of
    0.025 s samples at least twice the simulated span (so the series never repeats and
    carries content below 1/record); no mean bin, no rescaling to the exact sigma. Sampled at
    0.025 s, linearly interpolated at the RK4 stage times.
  - One realisation per segment for the aerostat (at the static CG height z_a); one per
    anemometer height for the whole flight (the tower records continuously, gaps included),
    with sigma_u = I U_ref at every height (the page's formula has no height in it), L_u(h)
    from the ESDU form and U(h) with the configured exponent.
  - Vane: the bearing the horizontal wind vector comes FROM. With y = z x (downwind) a
    positive v' turns the wind counter-clockwise, so the reading is mean - atan2(v', U + u')
    in this frame: the page's "plus" with v' counted positive the other way; the two are the
    same process. Speed: U(h) + u'_h as the page says (not the vector magnitude).
  - Meander: an exact discrete Gauss-Markov process at 0.1 s, stationary from its first
    sample, one realisation over the whole flight time line (linearly interpolated); it turns
    the mean wind, u', v' and the tether's wind together; the lateral force stays on the
    fixed inertial y; the static start ignores it.
Instruments and file
  - Segments follow each other on one time line, separated by a 75 s gap (default) with no
    aerostat data, a ``winch`` event (value null, text out/in) 0.5 s after a segment ends and
    a ``winch`` ``stop`` 1.5 s before the next ``tether_length`` event. Each segment's
    simulation starts 120 s before its first kept sample (dropped, not written).
  - DGPS at 10 Hz exactly on tenths of a GPST second (the truth record at 100 Hz, so no
    interpolation); 0.02 m (or ``position_noise`` sigma) white noise per axis; recorded
    sigma always 0.02 m; published 42 ms after the stamp.
  - Load cell: top-element tension linearly interpolated from the 100 Hz record at the
    instant (stamp - offset), stamps at 0.137 s + k 0.2 s after the segment start; 0.2 N
    white noise; ``raw`` like ``+00163.27N``; published 11 ms late.
  - Anemometers: 5 Hz speed = mean of the eight 0.025 s samples of U(h) + u'_h in the 0.2 s
    before the stamp, the page's literal reading, which averages below 0 at 3 or 5 m about
    once a flight (``speed_floor=True`` floors it at 0: cups do not turn backwards); 0.5 Hz
    direction = circular mean of the
    eighty samples' bearings in the 2 s before it; stamps at 0.05 s past the 0.2 s grid;
    published 6 ms late.
  - Default date 2024-09-17 14:05 UTC (GPST about 1.41e9 s), base 45.3 N 75.9 W, winch
    (12, -5, -1.5) m from the base antenna, wind FROM 247.3 deg; ``start_utc`` changes it.
  - log_time = GPST ns + 315 964 800 s; publish_time = log_time - 18 s + latency;
    gps_week/tow_s from the GPST stamp. Messages written in log-time order, zstd chunks of
    512 kB, JSON with draft-07 JSON Schemas named datas.<Type>.
"""

from bench.pageflight.flight import SITE, write_page_flight
from bench.pageflight.params import EFFECT_PARAMS, Effects, Physics, parse_effect_option
from bench.pageflight.segment import Segment, paper_stats, simulate_segment

__all__ = [
    "EFFECT_PARAMS",
    "SITE",
    "Effects",
    "Physics",
    "Segment",
    "paper_stats",
    "parse_effect_option",
    "simulate_segment",
    "write_page_flight",
]
