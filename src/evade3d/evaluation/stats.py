"""Statistics of a sweep: rates with exact (Clopper–Pearson) intervals, per method and class.

Definitions (one episode = one row of ``episodes.csv``):

- success: reached the goal without a collision; collision: true clearance below r_c;
  timeout: neither by ``max_time``.
- near miss: no collision, but the true clearance came below the near-collision radius
  r (``vehicle.safety_radius``) at some step — a collision the method escaped by less
  than its own safety margin.
- median time to goal and path length: over the successful episodes only.
- limit violations: the number of commands, over all episodes, that broke a vehicle
  limit (Eqs. 5, 6, 17); it should be 0 for every method.
- risk ratio: collision rate / collision rate of ``none`` on the same class and seeds
  (the episodes are paired: same scenario and simulation seed for every method); empty
  when ``none`` is not in the sweep, ``inf`` when ``none`` had no collision but the
  method had some, ``nan`` when neither had any.
- what the sonar saw of the obstacle hit (``collisions_by_sighting``): per collision, the
  pings with a return from it; "glimpsed" is at most ``GLIMPSE_PINGS`` of them, fewer
  than a track needs for its first velocity (three clouds).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np
from scipy.stats import beta

ALL_CLASSES = "all"
GLIMPSE_PINGS = 2  # pings: a track's first velocity needs three clouds
RESULT_COLUMNS = (
    "fault",
    "method",
    "class",
    "episodes",
    "successes",
    "success_rate",
    "success_lo",
    "success_hi",
    "collisions",
    "collision_rate",
    "collision_lo",
    "collision_hi",
    "near_miss_rate",
    "timeout_rate",
    "median_time_to_goal",
    "median_path_length",
    "limit_violations",
    "side_flip_rate",
    "fallback_share",
    "risk_ratio",
)


def clopper_pearson(k: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Exact two-sided interval of a binomial proportion k/n (Clopper & Pearson 1934).

    Returns (lo, hi); (0, 1) when n == 0. lo = B(α/2; k, n − k + 1), hi = B(1 − α/2;
    k + 1, n − k), with B the beta quantile, lo = 0 at k = 0 and hi = 1 at k = n.
    """
    if n == 0:
        return 0.0, 1.0
    if not 0 <= k <= n:
        raise ValueError(f"need 0 <= k <= n, got k = {k}, n = {n}")
    a = 1.0 - confidence
    lo = 0.0 if k == 0 else float(beta.ppf(a / 2.0, k, n - k + 1))
    hi = 1.0 if k == n else float(beta.ppf(1.0 - a / 2.0, k + 1, n - k))
    return lo, hi


def _median(values: Sequence[float]) -> float:
    return float(np.median(values)) if len(values) else math.nan


def summarize(
    rows: Iterable[Mapping[str, Any]],
    methods: Sequence[str],
    classes: Sequence[str],
    faults: Sequence[str] = ("nominal",),
) -> list[dict[str, Any]]:
    """One dict per (fault, method, class), classes then ``all``, in the given orders."""
    groups: dict[tuple[str, str, str], list[Mapping[str, Any]]] = {}
    for r in rows:
        groups.setdefault((r["fault"], r["method"], r["class"]), []).append(r)
    out: list[dict[str, Any]] = []
    for fault in faults:
        rates_none: dict[str, float] = {}
        block = []
        for method in methods:
            for cls in (*classes, ALL_CLASSES):
                if cls == ALL_CLASSES:
                    members = [r for c in classes for r in groups.get((fault, method, c), [])]
                else:
                    members = groups.get((fault, method, cls), [])
                stat = _group(fault, method, cls, members)
                if method == "none":
                    rates_none[cls] = stat["collision_rate"]
                block.append(stat)
        for stat in block:
            stat["risk_ratio"] = _risk_ratio(stat["collision_rate"], rates_none.get(stat["class"]))
        out.extend(block)
    return out


def _group(fault: str, method: str, cls: str, rows: Sequence[Mapping[str, Any]]) -> dict:
    n = len(rows)
    succ = [r for r in rows if r["reached_goal"] and not r["collided"]]
    k_s, k_c = len(succ), sum(bool(r["collided"]) for r in rows)
    s_lo, s_hi = clopper_pearson(k_s, n)
    c_lo, c_hi = clopper_pearson(k_c, n)
    rate = (lambda k: k / n) if n else (lambda k: math.nan)
    return {
        "fault": fault,
        "method": method,
        "class": cls,
        "episodes": n,
        "successes": k_s,
        "success_rate": rate(k_s),
        "success_lo": s_lo,
        "success_hi": s_hi,
        "collisions": k_c,
        "collision_rate": rate(k_c),
        "collision_lo": c_lo,
        "collision_hi": c_hi,
        "near_miss_rate": rate(sum(bool(r["near_miss"]) for r in rows)),
        "timeout_rate": rate(sum(not r["reached_goal"] and not r["collided"] for r in rows)),
        "median_time_to_goal": _median([r["time_to_goal"] for r in succ]),
        "median_path_length": _median([r["path_length"] for r in succ]),
        "limit_violations": int(sum(r["limit_violations"] for r in rows)),
        # sign changes of the yaw offset on consecutive avoiding steps (Episode.side_flips)
        "side_flip_rate": _pooled(rows, "side_flips", "avoiding_steps"),
        # steps with no command the method's own test accepts (Episode.fallback_steps)
        "fallback_share": _pooled(rows, "fallback_steps", "steps"),
        "risk_ratio": math.nan,
    }


def _pooled(rows: Sequence[Mapping[str, Any]], part: str, whole: str) -> float:
    """sum(part) / sum(whole) over the group's episodes (pooled, not a mean of rates);
    nan where whole sums to 0."""
    total = sum(r[whole] for r in rows)
    return sum(r[part] for r in rows) / total if total else math.nan


def _risk_ratio(rate: float, rate_none: float | None) -> float | None:
    if rate_none is None or math.isnan(rate):
        return None
    if rate_none == 0.0:
        return math.nan if rate == 0.0 else math.inf
    return rate / rate_none


def collisions_by_sighting(rows: Iterable[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Per (fault, method, class) with collisions, in the rows' order: how many, and how
    many of the obstacles hit had returned no point (``never_seen``), at most
    ``GLIMPSE_PINGS`` pings' (``glimpsed``) or more (``seen``), and the median time from
    the last return to the colliding step over those seen at all
    (``sim.Episode.collider_sightings``)."""
    groups: dict[tuple[str, str, str], list[Mapping[str, Any]]] = {}
    for r in rows:
        if r["collided"]:
            groups.setdefault((r["fault"], r["method"], r["class"]), []).append(r)
    out = []
    for (fault, method, cls), hits in groups.items():
        pings = [int(r["collider_pings"]) for r in hits]
        ages = [float(r["collider_last_seen_s"]) for r in hits if int(r["collider_pings"])]
        out.append(
            {
                "fault": fault,
                "method": method,
                "class": cls,
                "collisions": len(hits),
                "never_seen": sum(p == 0 for p in pings),
                "glimpsed": sum(0 < p <= GLIMPSE_PINGS for p in pings),
                "seen": sum(p > GLIMPSE_PINGS for p in pings),
                "median_last_seen_s": _median(ages),
            }
        )
    return out
