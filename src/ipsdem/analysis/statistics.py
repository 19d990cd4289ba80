"""Particle stress distributions, coordination and real units (sets A and E).

The paper shows the probability density of the average particle stress every
5 % porosity, normalised by its mean at 35 % porosity (docs/model.md 8.3),
and set A's rates in real units for the low, mean and high kinetics of wet
halite beside the experiment (section 6).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import NamedTuple

import numpy as np

from ipsdem.analysis.particle_stats import average_particle_stress
from ipsdem.analysis.rates import rate_curve, select_samples, timeseries_of
from ipsdem.analysis.simple_cubic import rate_vs_porosity
from ipsdem.experiments.paper_values import (  # the paper's distributions, every 5 %, and s_ref
    PDF_POROSITIES,
    REFERENCE_POROSITY,
)
from ipsdem.model.kinetics import z_from_material

#: The three estimates of the halite kinetics (ipsdem.model.kinetics.HALITE).
ESTIMATES = ("low", "mean", "high")


class StressPDF(NamedTuple):
    """Result of :func:`particle_stress_pdf` (B bins, M loaded particles)."""

    x: np.ndarray  # (B,) bin centres of s_j / s_ref [-]
    density: np.ndarray  # (B,) probability density P(x) [-]
    edges: np.ndarray  # (B + 1,) bin edges [-]
    values: np.ndarray  # (M,) s_j / s_ref of each particle with a load-bearing contact [-]
    s_ref: float  # the reference stress [Pa]


def _stress_arrays(snapshot):
    """``(n, i, j, normal_force, contact_area)`` of a snapshot dict or such a tuple."""
    if isinstance(snapshot, Mapping):
        n = len(snapshot["radius"]) if "radius" in snapshot else len(snapshot["position"])
        return (n, snapshot["i"], snapshot["j"], snapshot["normal_force"],
                snapshot["contact_area"])
    n, i, j, fn, area = snapshot
    return int(n), i, j, fn, area


def particle_stresses(snapshot) -> np.ndarray:
    """``s_j`` [Pa] of each particle with at least one load-bearing contact, (M,).

    ``s_j = (1/N_j) sum_i Fn_ij,z / A_ij`` (docs/model.md 8.3, recon) from
    :func:`ipsdem.analysis.particle_stats.average_particle_stress`.  ``snapshot``: a
    results snapshot dict (``radius`` or ``position``, ``i``, ``j``,
    ``normal_force`` (Nc, 3) N, ``contact_area`` (Nc,) m^2) or a tuple
    ``(n, i, j, normal_force, contact_area)``.
    """
    stress, count = average_particle_stress(*_stress_arrays(snapshot))
    return stress[count > 0]


def omega_terms(snapshot) -> np.ndarray:
    """``Fn,z / A^2`` [Pa m^-2] of each load-bearing contact of a snapshot, (Nc,): the
    terms whose mean is ``omega`` (docs/model.md 8.3, recon).  ``snapshot`` as in
    :func:`particle_stresses`."""
    _, _, _, fn, area = _stress_arrays(snapshot)
    fn, area = np.asarray(fn, dtype=float), np.asarray(area, dtype=float)
    loaded = (np.einsum("ij,ij->i", fn, fn) > 0.0) & (area > 0.0)
    return np.abs(fn[loaded, 2]) / area[loaded] ** 2


def largest_share(values, count: int = 10) -> float:
    """The fraction of ``sum(values)`` that its ``count`` largest values hold (derived):
    near ``count / len(values)`` for a narrow distribution, near 1 where a few terms
    make the mean.  NaN for an empty or zero sum."""
    if int(count) < 1:
        raise ValueError(f"count = {count}: the number of largest values, at least 1")
    v = np.asarray(values, dtype=float)
    total = float(v.sum()) if v.size else 0.0
    if total <= 0.0:
        return math.nan
    k = min(int(count), v.size)
    return float(np.partition(v, v.size - k)[v.size - k:].sum() / total)


def reference_stress(snapshot) -> float:
    """``s_ref`` = mean of ``s_j`` over particles with load-bearing contacts [Pa].

    The paper takes it at 35 % porosity (docs/model.md 8.3; see
    :func:`snapshots_at_porosities`).  ``snapshot`` as in :func:`particle_stresses`.
    """
    s = particle_stresses(snapshot)
    if s.size == 0:
        raise ValueError("the snapshot has no load-bearing contacts")
    return float(s.mean())


def particle_stress_pdf(snapshot, s_ref: float | None = None, bins=50) -> StressPDF:
    """Probability density of ``x = s_j / s_ref`` over the loaded particles.

    ``P(x) = c_b / (M w_b)`` for bin ``b`` of width ``w_b`` holding ``c_b`` of
    the ``M`` particles with load-bearing contacts (docs/model.md 8.3,
    recon), so ``sum P w = 1`` when the edges cover all ``x`` (the fraction
    inside the edges otherwise).  ``snapshot`` as in :func:`particle_stresses`;
    ``s_ref`` [Pa], default :func:`reference_stress` of this snapshot;
    ``bins`` an int (equal bins on ``[0, max x]``) or an array of edges.
    """
    s = particle_stresses(snapshot)
    if s.size == 0:
        raise ValueError("the snapshot has no load-bearing contacts")
    if s_ref is None:
        s_ref = float(s.mean())
    if not s_ref > 0:
        raise ValueError(f"s_ref must be > 0, got {s_ref}")
    x = s / s_ref
    if isinstance(bins, (int, np.integer)):
        hi = float(x.max())
        edges = np.linspace(0.0, hi if hi > 0 else 1.0, int(bins) + 1)
    else:
        edges = np.asarray(bins, dtype=float)
    counts, edges = np.histogram(x, bins=edges)
    density = counts / (x.size * np.diff(edges))
    return StressPDF(0.5 * (edges[1:] + edges[:-1]), density, edges, x, float(s_ref))


def _snapshots(source) -> list:
    return list(getattr(source, "snapshots", source))


def _pressure_solution_phases(source):
    """Phase indices with pressure solution on (``z_model > 0``), or None if unknown."""
    ts = getattr(source, "timeseries", None)
    if ts is None or "z_model" not in ts or "phase" not in ts:
        return None
    on = np.asarray(ts["z_model"], dtype=float) > 0.0
    return set(np.unique(np.asarray(ts["phase"])[on]).tolist())


def snapshots_at_porosities(results, targets=PDF_POROSITIES, tol: float = 0.005,
                            phase=None) -> dict:
    """The snapshot nearest to each target porosity, ``{target: snapshot or None}``.

    ``results``: a Results object or a list of snapshot dicts (attribute
    ``porosity``); ``targets`` porosities [-]; ``tol`` the largest accepted
    ``|porosity - target|`` (None when no snapshot is that close).
    ``phase``: None for snapshots of phases with pressure solution on (all when
    unknown), ``"all"``, or a phase index or name.
    """
    snaps = _snapshots(results)
    if phase is None:
        phases = _pressure_solution_phases(results)
        if phases is not None:
            snaps = [s for s in snaps if int(s.get("phase", -1)) in phases]
    elif phase != "all":
        if isinstance(phase, str):
            names = list(getattr(results, "phase_names", []))
            if phase not in names:
                raise ValueError(f"no phase named {phase!r}; phases are {names}")
            phase = names.index(phase)
        snaps = [s for s in snaps if int(s.get("phase", -1)) == int(phase)]
    phis = np.array([float(s["porosity"]) for s in snaps])
    out = {}
    for target in targets:
        if phis.size == 0:
            out[target] = None
            continue
        k = int(np.argmin(np.abs(phis - target)))
        out[target] = snaps[k] if abs(phis[k] - target) <= tol else None
    return out


def stress_pdfs(results, targets=PDF_POROSITIES, bins=50, tol: float = 0.005,
                ref_porosity: float = REFERENCE_POROSITY, phase=None) -> dict:
    """:func:`particle_stress_pdf` at each target porosity with ``s_ref`` from ``ref_porosity``.

    ``{target: StressPDF or None}``; ``s_ref`` is :func:`reference_stress` of the
    snapshot nearest ``ref_porosity`` (docs/model.md 8.3); ValueError if
    there is none within ``tol``.  ``bins`` as edges shared by all (an int
    gives equal bins on ``[0, max x over all targets]``; :func:`shared_bin_pdfs`).
    """
    ref = snapshots_at_porosities(results, (ref_porosity,), tol, phase)[ref_porosity]
    if ref is None:
        raise ValueError(f"no snapshot within {tol} of the reference porosity {ref_porosity}")
    s_ref = reference_stress(ref)
    return shared_bin_pdfs(snapshots_at_porosities(results, targets, tol, phase), s_ref, bins)


def shared_bin_pdfs(snapshots: Mapping, s_ref: float, bins=50, *,
                    percentile: float | None = None, errors: str = "raise") -> dict:
    """:func:`particle_stress_pdf` of several snapshots on one set of edges.

    Returns ``{key: StressPDF or None}``.

    ``snapshots``: ``{key: snapshot or None}`` (None gives None), ``s_ref`` [Pa].
    ``bins``: an array of edges, or an int for that many equal bins on
    ``[0, x_max]``, ``x_max`` the largest ``s_j / s_ref`` over the snapshots
    (1 where there is none).  ``percentile``: take ``x_max`` as the largest
    ``percentile``-th percentile of ``s_j / s_ref`` instead, so that a few most
    loaded particles do not set the common range and leave most bins empty
    (the set summaries use 99.5; the particles above fall outside the edges,
    and the density then sums to the fraction inside them, as
    :func:`particle_stress_pdf` says).  ``errors``: ``"raise"`` passes on the
    ValueError of a snapshot without load-bearing contacts (or of an ``s_ref``
    that is not > 0); ``"none"`` gives None for it (a set summary reports the
    missing distribution rather than stopping).
    """
    if errors not in ("raise", "none"):
        raise ValueError(f"errors must be 'raise' or 'none', got {errors!r}")
    if isinstance(bins, (int, np.integer)):
        xmax = 0.0
        for snap in snapshots.values():
            if snap is None:
                continue
            s = particle_stresses(snap)
            if s.size:
                top = s.max() if percentile is None else np.percentile(s, percentile)
                xmax = max(xmax, float(top) / s_ref)
        bins = np.linspace(0.0, xmax if xmax > 0 else 1.0, int(bins) + 1)
    out = {}
    for key, snap in snapshots.items():
        try:
            out[key] = None if snap is None else particle_stress_pdf(snap, s_ref, bins)
        except ValueError:
            if errors == "raise":
                raise
            out[key] = None
    return out


def coordination_vs_porosity(results, phase=None) -> tuple[np.ndarray, np.ndarray]:
    """``(porosity (T,) [-], coordination 2 Nc / N (T,) [-])`` of the selected samples.

    ``phase`` as in :func:`ipsdem.analysis.rates.select_samples` (default the
    samples with pressure solution on).
    """
    ts = timeseries_of(results)
    mask = select_samples(results, phase)
    return (np.asarray(ts["porosity"], dtype=float)[mask],
            np.asarray(ts["coordination"], dtype=float)[mask])


def real_rate_from_star(rate_star, z_real: float, stress: float, real_radius: float,
                        exponent: int = 3):
    """``rate = rate* Z sigma / r^3`` [1/s] (docs/model.md 7.1, recon).

    ``z_real`` [m^3 Pa^-1 s^-1], ``stress`` [Pa], ``real_radius`` the real
    r_min [m] (``r^1`` and ``Z_i`` for the interface law, ``exponent=1``).
    """
    return np.asarray(rate_star, dtype=float) * z_real * stress / real_radius**exponent


def real_units_for_halite(results_or_rates, temperature: float, real_radius: float, *,
                          stress: float | None = None, estimates=ESTIMATES,
                          **rate_kw) -> dict:
    """Set A in real units for the low, mean and high kinetics of wet halite.

    ``rate_real = rate* Z_d(T) sigma / r_real^3`` for each estimate (docs/model.md
    7.1, recon), with ``Z_d`` from :func:`ipsdem.model.kinetics.z_from_material`.

    ``results_or_rates``: a Results object (its rate* curve,
    :func:`ipsdem.analysis.rates.rate_curve` with ``units="star"`` and
    ``rate_kw``) or a tuple ``(porosity (K,), rate_star (K,))``.
    ``temperature`` [K] (40 C = 313.15 K); ``real_radius`` the real grain
    radius that maps onto the model's r_min [m] (set A: 31.5e-6);
    ``stress`` the axial stress [Pa] (default for Results: the median
    ``wall_stress`` of the selected samples, which the servo holds at the set
    point; required for arrays).
    Returns ``{estimate: (porosity (K,), rate_real (K,) [1/s])}``.
    """
    if isinstance(results_or_rates, (tuple, list)):
        phi, rate_star = (np.asarray(a, dtype=float) for a in results_or_rates)
        if stress is None:
            raise ValueError("give the axial stress [Pa] with arrays of rate*")
    else:
        curve = rate_curve(results_or_rates, "star", **rate_kw)
        phi, rate_star = curve.porosity, curve.rate
        if stress is None:
            ts = timeseries_of(results_or_rates)
            mask = select_samples(results_or_rates, rate_kw.get("phase"))
            stress = float(np.median(np.asarray(ts["wall_stress"], dtype=float)[mask]))
    if not stress > 0:
        raise ValueError(f"stress must be > 0, got {stress}")
    return real_units_from_star(phi, rate_star, stress, real_radius, temperature,
                                estimates=estimates)


def real_units_from_star(porosity, rate_star, stress: float, real_radius: float,
                         temperature: float, *, material: str = "halite",
                         estimates=ESTIMATES) -> dict:
    """``{estimate: (porosity, rate_real [1/s])}``, ``rate_real = rate* Z_d(T) sigma / r_real^3``.

    docs/model.md 7.1, recon, with ``Z_d`` of each estimate of ``material``
    from :func:`ipsdem.model.kinetics.z_from_material`.  The arithmetic of
    :func:`real_units_for_halite` without its checks: ``stress`` [Pa] is used as
    given, so a run whose stress is unknown (NaN) gives NaN rates, which a set
    summary reports, instead of a ValueError; and the material is a parameter
    (a set's manifest names it).  ``porosity`` and ``rate_star`` arrays or floats
    of one shape; ``porosity`` is returned as given.
    """
    return {est: (porosity, real_rate_from_star(rate_star,
                                                z_from_material(material, temperature, est),
                                                stress, real_radius))
            for est in estimates}


def analytical_curve(porosity, stress: float, radius: float, temperature: float, *,
                     estimates=ESTIMATES, material: str = "halite",
                     c: float = 2.0 * math.pi) -> dict:
    """The simple cubic model's real rate [1/s] for each kinetics estimate.

    :func:`ipsdem.analysis.simple_cubic.rate_vs_porosity` (docs/model.md 10,
    derived): ``porosity`` array [-] below 47.64 %, ``stress`` [Pa], grain
    ``radius`` [m], ``temperature`` [K].  Returns ``{estimate: rate (shape of porosity)}``.
    """
    return {est: rate_vs_porosity(porosity, stress, radius, temperature, material, est, c)
            for est in estimates}
