"""Which pings of a box-in were used and why each other was not: duplicate replies and the
result JSON's ``pings`` block.

A duplicate reply is a ping of the same transponder whose transmit time is within
:data:`DUPLICATE_TOLERANCE_S` of another's (a transponder that answered twice, or a log that
wrote one reply twice). The policy (:data:`DUPLICATE_POLICIES`) says what becomes of them:
``first`` keeps the first reply of each group (in table order) and rejects the others,
``drop`` rejects every reply of the group, ``keep`` uses them all. Rejected replies have the
reason ``duplicate_reply``. docs/box-in.md, "Duplicate replies".
"""

from __future__ import annotations

import numpy as np

__all__ = ["DUPLICATE_POLICIES", "DUPLICATE_REASON", "DUPLICATE_TOLERANCE_S", "MAX_DUPLICATE_EXAMPLES",
           "MAX_REJECTED_LISTED", "duplicate_replies", "with_duplicates", "row_ranges", "pings_block"]

#: What becomes of duplicate replies: keep the first, drop them all, or keep them all.
DUPLICATE_POLICIES = ("first", "drop", "keep")
#: The rejection reason of a duplicate reply.
DUPLICATE_REASON = "duplicate_reply"
#: Two replies of one transponder whose transmit times differ by at most this (s) are duplicates.
DUPLICATE_TOLERANCE_S = 1e-3
#: Groups of duplicates shown as examples (rows and transmit time) in the result.
MAX_DUPLICATE_EXAMPLES = 5
#: Rejected pings listed one by one in the result JSON; beyond it only counted by reason.
MAX_REJECTED_LISTED = 10_000


def duplicate_replies(transponder: np.ndarray, time_tx: np.ndarray, policy: str = "first",
                      tolerance_s: float = DUPLICATE_TOLERANCE_S) -> tuple[np.ndarray, dict]:
    """Find the duplicate replies and apply ``policy``.

    transponder (N,) ids, time_tx (N,) s. Returns (reject (N,) bool: the pings the policy
    rejects, report dict: policy, tolerance_s, groups, pings in them, rejected and up to
    :data:`MAX_DUPLICATE_EXAMPLES` examples, each {transponder, time_tx, rows} with rows
    1-based data rows of the table). A group chains replies each within ``tolerance_s`` of the
    one before (in time order)."""
    if policy not in DUPLICATE_POLICIES:
        raise ValueError(f"duplicates policy must be one of {', '.join(DUPLICATE_POLICIES)}, got {policy!r}")
    ids = np.asarray(transponder).astype(str)
    t = np.asarray(time_tx, dtype=float)
    n = len(t)
    order = np.lexsort((np.arange(n), t, ids))
    same = np.zeros(n, dtype=bool)
    if n > 1:
        same[1:] = (ids[order][1:] == ids[order][:-1]) & (np.abs(np.diff(t[order])) <= tolerance_s)
    group = np.cumsum(~same) - 1                       # group number of each ping in sorted order
    size = np.bincount(group)
    dup_sorted = size[group] > 1
    reject = np.zeros(n, dtype=bool)
    examples: list[dict] = []
    for g in np.flatnonzero(size > 1):
        rows = np.sort(order[group == g])
        if policy == "first":
            reject[rows[1:]] = True
        elif policy == "drop":
            reject[rows] = True
        if len(examples) < MAX_DUPLICATE_EXAMPLES:
            examples.append({"transponder": str(ids[rows[0]]), "time_tx": float(t[rows[0]]),
                             "rows": [int(r) + 1 for r in rows]})
    report = {"policy": policy, "tolerance_s": float(tolerance_s), "groups": int(np.sum(size > 1)),
              "pings": int(dup_sorted.sum()), "rejected": int(reject.sum()), "examples": examples}
    return reject, report


def with_duplicates(reason: np.ndarray | None, duplicate: np.ndarray) -> np.ndarray | None:
    """Per-ping reasons to reject before a fit (``""``: none; None: no ping has one) with
    :data:`DUPLICATE_REASON` where ``duplicate`` (N,) bool is set; as given when none is."""
    duplicate = np.asarray(duplicate, dtype=bool)
    if not duplicate.any():
        return reason
    return np.where(duplicate, DUPLICATE_REASON, "" if reason is None else reason).astype(object)


def row_ranges(rows: np.ndarray) -> str:
    """0-based row indices as 1-based data rows in compact ranges: ``"1-40,42,44-50"``
    (empty: ``""``)."""
    r = np.unique(np.asarray(rows, dtype=int)) + 1
    if r.size == 0:
        return ""
    cut = np.flatnonzero(np.diff(r) > 1)
    starts, ends = r[np.r_[0, cut + 1]], r[np.r_[cut, r.size - 1]]
    return ",".join(str(a) if a == b else f"{a}-{b}" for a, b in zip(starts, ends))


def pings_block(reason: np.ndarray, duplicates: dict | None) -> dict:
    """The result JSON's ``pings`` block from each ping's rejection reason (``""``: used).

    ``used``: the used rows in compact ranges (:func:`row_ranges`); ``rejected``: one
    {row, reason} per rejected ping in row order, at most :data:`MAX_REJECTED_LISTED`
    (``rejected_not_listed`` counts the others, all of them counted by reason in the result's
    ``rejected``); ``duplicates``: :func:`duplicate_replies`' report. Rows are 1-based data
    rows of the table (row 1: the first after the header)."""
    reason = np.asarray(reason).astype(str)
    bad = np.flatnonzero(reason != "")
    listed = bad[:MAX_REJECTED_LISTED]
    return {"rows": "1-based data rows of the ping table (row 1: the first after the header)",
            "n_pings": int(len(reason)), "n_used": int(len(reason) - len(bad)),
            "used": row_ranges(np.flatnonzero(reason == "")),
            "rejected": [{"row": int(i) + 1, "reason": str(reason[i])} for i in listed],
            "rejected_not_listed": int(len(bad) - len(listed)), "duplicates": duplicates}
