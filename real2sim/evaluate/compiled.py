"""The per-state work of :mod:`real2sim.evaluate.optimum`, compiled with numba.

Two thirds of exact TA's time in Python was per-state work: merging a state into a node's
bucket, the dominance test and the suffix test, about 2.7 µs per state. Here the same forward
program runs on flat arrays for episodes of at most 64 objects (the bitsets fit a uint64), and
it is a replica, not an approximation: states are generated, merged, ordered, pruned and kept in
exactly the order of :meth:`EpisodeSearch._forward`, so the optimum, the TA, the trajectory each
returns and the state counts are the same as the Python program's (tests compare them).

A layer is a run of states grouped by node, nodes in the order the Python program's dict meets
them: state ``i`` is ``(node[i], live_found[i], dead[i], agree[i], parent[i])`` with ``parent``
the index of the state it extends (-1 at the start). ``layer_begin[t]`` to ``layer_begin[t+1]``
is timestep index ``t``.

Compiled once per machine (``cache=True``: numba keeps the machine code beside this file or in
``NUMBA_CACHE_DIR``), so a worker process loads it instead of compiling it again.
"""

from __future__ import annotations

import numpy as np
from numba import njit

_M1 = np.uint64(0x5555555555555555)
_M2 = np.uint64(0x3333333333333333)
_M4 = np.uint64(0x0F0F0F0F0F0F0F0F)
_H01 = np.uint64(0x0101010101010101)
_S1 = np.uint64(1)
_S2 = np.uint64(2)
_S4 = np.uint64(4)
_S56 = np.uint64(56)
_PACK = np.int64(1) << np.int64(20)
"""Sort keys pack three small counts (objects, agreement, dead; each below 2^20) in one int64."""


@njit(cache=True, inline="always")
def popcount(x: np.uint64) -> np.int64:
    """Set bits of a uint64 (the SWAR count; LLVM turns it into the CPU's popcnt)."""
    x = x - ((x >> _S1) & _M1)
    x = (x & _M2) + ((x >> _S2) & _M2)
    x = (x + (x >> _S4)) & _M4
    return np.int64((x * _H01) >> _S56)


@njit(cache=True, inline="always")
def _dominates(other_dead: int, other_live: np.uint64, dead: int, live_found: np.uint64) -> bool:
    """Does ``(L', d')`` dominate ``(L, d)``: ``d' >= d + |L - L'|`` (every continuation
    finds at least as many objects from it)?"""
    if other_dead < dead:
        return False
    missing = live_found & ~other_live
    return bool(missing == 0 or (other_dead > dead and popcount(missing) <= other_dead - dead))


@njit(cache=True)
def _grown(array: np.ndarray, size: int) -> np.ndarray:
    bigger = np.empty(max(size, 2 * array.size), dtype=array.dtype)
    bigger[: array.size] = array
    return bigger


@njit(cache=True, inline="always")
def _alive(
    begin: np.ndarray,
    end: np.ndarray,
    suffix_live: np.ndarray,
    suffix_dead: np.ndarray,
    value: int,
    t: int,
    v: int,
    live_found: np.uint64,
    dead: int | np.int64,
) -> bool:
    """Does some suffix set at (t, v) complete the state ``(L, d)`` to ``value`` objects?"""
    for s in range(begin[t, v], end[t, v]):
        if dead + suffix_dead[s] + popcount(live_found | suffix_live[s]) >= value:
            return True
    return False


@njit(cache=True)
def forward(
    r: int,
    steps: int,
    succ_begin: np.ndarray,
    succ: np.ndarray,
    masks: np.ndarray,
    live: np.ndarray,
    new: np.ndarray,
    agent: np.ndarray,
    threshold: int,
    beam: int,
    agreement_first: bool,
    use_suffix: bool,
    on: np.ndarray,
    suffix_begin: np.ndarray,
    suffix_end: np.ndarray,
    suffix_live: np.ndarray,
    suffix_dead: np.ndarray,
    value: int,
    agreement_floor: int,
    use_future: bool,
    future: np.ndarray,
    objects_value: int,
    objects_top: int,
    levels: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:meth:`EpisodeSearch._forward` on arrays (``beam`` 0: no beam; ``agent`` all -1: none;
    ``objects_value`` 0: no object-aware bound). Returns the layers' states (module doc)."""
    n = masks.shape[1]
    capacity = 1024
    node = np.empty(capacity, np.int64)
    kept_live = np.empty(capacity, np.uint64)
    dead = np.empty(capacity, np.int64)
    agree = np.empty(capacity, np.int64)
    parent = np.empty(capacity, np.int64)
    layer_begin = np.zeros(steps + 1, np.int64)
    count = 0

    start_bits = masks[0, r]
    start_live = start_bits & live[0, r]
    start_dead = popcount(start_bits) - popcount(start_live)
    if not use_suffix or _alive(
        suffix_begin, suffix_end, suffix_live, suffix_dead, value, 0, r, start_live, start_dead
    ):
        node[0] = r
        kept_live[0] = start_live
        dead[0] = start_dead
        agree[0] = 1 if agent[0] == r else 0
        parent[0] = -1
        count = 1
    layer_begin[1] = count

    first_seen = np.empty(n, np.int64)
    node_begin = np.empty(n, np.int64)
    node_end = np.empty(n, np.int64)
    for t in range(steps - 1):
        low, high = layer_begin[t], layer_begin[t + 1]
        target = agent[t + 1]
        most = 0
        for i in range(low, high):
            most += succ_begin[node[i] + 1] - succ_begin[node[i]]
        c_node = np.empty(most, np.int64)
        c_live = np.empty(most, np.uint64)
        c_dead = np.empty(most, np.int64)
        c_agree = np.empty(most, np.int64)
        c_parent = np.empty(most, np.int64)
        first_seen[:] = -1
        met = 0
        m = 0
        i = low
        while i < high:  # the states of one node are consecutive
            v = node[i]
            j = i
            while j < high and node[j] == v:
                j += 1
            for e in range(succ_begin[v], succ_begin[v + 1]):
                u = succ[e]
                if use_suffix and not on[t + 1, u]:
                    continue
                if first_seen[u] < 0:  # the Python dict's order of nodes
                    first_seen[u] = met
                    met += 1
                found = masks[t + 1, u]
                keep = live[t + 1, u]
                gain = 1 if u == target else 0
                least = agreement_floor - future[t + 1, u] - gain if use_future else 0
                for s in range(i, j):
                    if agree[s] < least:
                        continue
                    merged = kept_live[s] | found
                    kept = merged & keep
                    c_node[m] = u
                    c_live[m] = kept
                    c_dead[m] = dead[s] + popcount(merged) - popcount(kept)
                    c_agree[m] = agree[s] + gain
                    c_parent[m] = s
                    m += 1
            i = j
        # Merge equal (u, L, d): two stable sorts keep the generation order within a key, so
        # the first state with the most agreement wins, as in the Python bucket.
        order = np.argsort(c_live[:m], kind="mergesort")
        grouping = c_node[:m] * 128 + c_dead[:m]  # d <= 64 objects
        order = order[np.argsort(grouping[order], kind="mergesort")]
        node_begin[:] = -1
        u_live = np.empty(m, np.uint64)
        u_dead = np.empty(m, np.int64)
        u_agree = np.empty(m, np.int64)
        u_parent = np.empty(m, np.int64)
        unique = 0
        k = 0
        while k < m:
            first = order[k]
            best = first
            g = k + 1
            while g < m:
                other = order[g]
                if (
                    c_node[other] != c_node[first]
                    or c_dead[other] != c_dead[first]
                    or c_live[other] != c_live[first]
                ):
                    break
                if c_agree[other] > c_agree[best]:
                    best = other
                g += 1
            u = c_node[first]
            if node_begin[u] < 0:
                node_begin[u] = unique
            node_end[u] = unique + 1
            u_live[unique] = c_live[best]
            u_dead[unique] = c_dead[best]
            u_agree[unique] = c_agree[best]
            u_parent[unique] = c_parent[best]
            unique += 1
            k = g
        by_meeting = np.empty(met, np.int64)
        for u in range(n):
            if first_seen[u] >= 0:
                by_meeting[first_seen[u]] = u
        for w in range(met):
            u = by_meeting[w]
            if node_begin[u] < 0:
                continue
            keep = live[t + 1, u]
            cap = new[t + 1, u]
            need = agreement_floor - future[t + 1, u] if use_future else 0
            size = node_end[u] - node_begin[u]
            i_index = np.empty(size, np.int64)
            i_key = np.empty(size, np.int64)
            items = 0
            for q in range(node_begin[u], node_end[u]):
                a = u_agree[q]
                if a < need:
                    continue
                lf = u_live[q]
                d = u_dead[q]
                c = popcount(lf)
                if objects_value > 0 and d + c < objects_value:
                    wanted = agreement_floor - a
                    if wanted > objects_top:
                        continue
                    if popcount(keep & ~lf & levels[t + 1, u, max(wanted, 0)]) < (
                        objects_value - d - c
                    ):
                        continue
                if d + c + min(popcount(keep & ~lf), cap) >= threshold:
                    i_index[items] = q
                    if agreement_first:
                        i_key[items] = (a * _PACK + d + c) * _PACK + d
                    else:
                        i_key[items] = ((d + c) * _PACK + a) * _PACK + d
                    items += 1
            if items == 0:
                continue
            i_index = i_index[:items]
            # Descending by (key, L): ascending by L then stably by key, read backwards.
            by_live = np.argsort(u_live[i_index], kind="mergesort")
            sorted_index = i_index[by_live]
            sorted_index = sorted_index[np.argsort(i_key[:items][by_live], kind="mergesort")]
            front = np.empty(items, np.int64)
            size_front = 0
            for z in range(items - 1, -1, -1):
                q = sorted_index[z]
                a = u_agree[q]
                d = u_dead[q]
                lf = u_live[q]
                dominated = False
                for f in range(size_front):
                    o = front[f]
                    if u_agree[o] >= a and _dominates(u_dead[o], u_live[o], d, lf):
                        dominated = True
                        break
                if dominated:
                    continue
                if (
                    beam > 0
                    and use_suffix
                    and not _alive(
                        suffix_begin, suffix_end, suffix_live, suffix_dead, value, t + 1, u, lf, d
                    )
                ):
                    continue  # not alive: nor is anything it dominates
                front[size_front] = q
                size_front += 1
                if beam > 0 and size_front == beam:
                    break
            for f in range(size_front):
                q = front[f]
                if (
                    beam == 0
                    and use_suffix
                    and not _alive(
                        suffix_begin,
                        suffix_end,
                        suffix_live,
                        suffix_dead,
                        value,
                        t + 1,
                        u,
                        u_live[q],
                        u_dead[q],
                    )
                ):
                    continue
                if count == node.size:
                    node = _grown(node, count + 1)
                    kept_live = _grown(kept_live, count + 1)
                    dead = _grown(dead, count + 1)
                    agree = _grown(agree, count + 1)
                    parent = _grown(parent, count + 1)
                node[count] = u
                kept_live[count] = u_live[q]
                dead[count] = u_dead[q]
                agree[count] = u_agree[q]
                parent[count] = u_parent[q]
                count += 1
        layer_begin[t + 2] = count
    return (
        layer_begin,
        node[:count],
        kept_live[:count],
        dead[:count],
        agree[:count],
        parent[:count],
    )


@njit(cache=True)
def best_final(
    layer_begin: np.ndarray,
    node: np.ndarray,
    kept_live: np.ndarray,
    dead: np.ndarray,
    agree: np.ndarray,
    parent: np.ndarray,
    threshold: int,
    agreement_only: bool,
) -> tuple[int, np.ndarray]:
    """The best final state with at least ``threshold`` objects (most objects then most
    agreement, or with ``agreement_only`` most agreement; the first such state wins ties, as in
    the Python program): its objects (or agreement) and trajectory (node indices), or
    ``(-1, [])`` when there is none."""
    steps = layer_begin.size - 1
    best = -1
    best_total = -1
    best_agree = -1
    for i in range(layer_begin[steps - 1], layer_begin[steps]):
        total = dead[i] + popcount(kept_live[i])
        if total < threshold:
            continue
        if agreement_only:
            better = best < 0 or agree[i] > best_agree
        else:
            better = (
                best < 0 or total > best_total or (total == best_total and agree[i] > best_agree)
            )
        if better:
            best, best_total, best_agree = i, total, agree[i]
    if best < 0:
        return -1, np.empty(0, np.int64)
    trajectory = np.empty(steps, np.int64)
    i = best
    for t in range(steps - 1, -1, -1):
        trajectory[t] = node[i]
        i = parent[i]
    return (best_agree if agreement_only else best_total), trajectory


@njit(cache=True)
def gain_levels(gain: np.ndarray, objects: np.ndarray, top: int) -> np.ndarray:
    """``levels[t, v, g]``: the objects (bits) whose ``gain[t, v]`` is at least ``g``, g = 0..top
    (:meth:`_ObjectFuture.levels` for every (t, v) at once)."""
    steps, n, count = gain.shape
    levels = np.zeros((steps, n, top + 1), np.uint64)
    for t in range(steps):
        for v in range(n):
            for k in range(count):
                g = gain[t, v, k]
                if g >= 0:
                    levels[t, v, min(g, top)] |= np.uint64(1) << np.uint64(objects[k])
            for g in range(top - 1, -1, -1):
                levels[t, v, g] |= levels[t, v, g + 1]
    return levels


@njit(cache=True)
def agreement_future(
    succ_begin: np.ndarray, succ: np.ndarray, on: np.ndarray, agent: np.ndarray
) -> np.ndarray:
    """:meth:`EpisodeSearch._agreement_future` on arrays: ``future[t, v]``, the most agreement
    after ``t`` of a walk from ``v`` through nodes where optimal trajectories can be."""
    steps, n = on.shape
    future = np.zeros((steps, n), np.int64)
    for t in range(steps - 2, -1, -1):
        target = agent[t + 1]
        for v in range(n):
            if not on[t, v]:
                continue
            best = -1
            for e in range(succ_begin[v], succ_begin[v + 1]):
                u = succ[e]
                if on[t + 1, u]:
                    gain = future[t + 1, u] + (1 if u == target else 0)
                    if gain > best:
                        best = gain
            future[t, v] = max(best, 0)
    return future


@njit(cache=True)
def object_gains(
    succ_begin: np.ndarray,
    succ: np.ndarray,
    masks: np.ndarray,
    on: np.ndarray,
    agent: np.ndarray,
    objects: np.ndarray,
    none: int,
) -> np.ndarray:
    """:meth:`_ObjectFuture.of`'s backward program on arrays: ``gain[t, v, k]``, the most
    agreement after ``t`` of a walk from ``v`` through the optimal trajectories' nodes that
    finds object ``objects[k]`` after ``t`` (``none`` and below: no such walk)."""
    steps, n = on.shape
    count = objects.size
    gains = np.full((steps, n, count), none, np.int64)
    every = np.zeros(n, np.int64)  # the most agreement after t, any walk
    for t in range(steps - 2, -1, -1):
        target = agent[t + 1]
        now = np.empty(n, np.int64)
        for v in range(n):
            if succ_begin[v] == succ_begin[v + 1]:
                now[v] = none
                continue
            best_every = none
            first = True
            for e in range(succ_begin[v], succ_begin[v + 1]):
                u = succ[e]
                usable = on[t, v] and on[t + 1, u]
                step = 1 if u == target else 0
                through_every = step + every[u] if usable else none
                if first or through_every > best_every:
                    best_every = through_every
                found = masks[t + 1, u]
                for k in range(count):
                    if usable:
                        if (found >> np.uint64(objects[k])) & np.uint64(1):
                            through = every[u] + step
                        else:
                            through = gains[t + 1, u, k] + step
                    else:
                        through = none
                    if first or through > gains[t, v, k]:
                        gains[t, v, k] = through
                first = False
            now[v] = best_every
            for k in range(count):
                if gains[t, v, k] < none:
                    gains[t, v, k] = none
        every = now
    return gains


@njit(cache=True)
def suffix_sets(
    r: int, value: int, succ_begin: np.ndarray, succ: np.ndarray, masks: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:meth:`EpisodeSearch.suffix_sets` on arrays: ``(on, begin, end, L, d)`` as in
    ``_Suffixes.flat``, each (t, v)'s sets in the Python program's order."""
    steps, n = masks.shape
    # The prefix union: what some walk from r has found by t if it is at v at t.
    reached = np.zeros((steps, n), np.bool_)
    before = np.zeros((steps, n), np.uint64)
    reached[0, r] = True
    before[0, r] = masks[0, r]
    for t in range(steps - 1):
        for v in range(n):
            if not reached[t, v]:
                continue
            for e in range(succ_begin[v], succ_begin[v + 1]):
                u = succ[e]
                merged = before[t, v] | masks[t + 1, u]
                before[t + 1, u] = before[t + 1, u] | merged if reached[t + 1, u] else merged
                reached[t + 1, u] = True
    capacity = 1024
    all_live = np.empty(capacity, np.uint64)
    all_dead = np.empty(capacity, np.int64)
    begin = np.zeros((steps, n), np.int64)
    end = np.zeros((steps, n), np.int64)
    count = 0
    for v in range(n):
        if reached[steps - 1, v]:
            if count == all_live.size:
                all_live = _grown(all_live, count + 1)
                all_dead = _grown(all_dead, count + 1)
            begin[steps - 1, v] = count
            all_live[count] = 0
            all_dead[count] = 0
            count += 1
            end[steps - 1, v] = count
    for t in range(steps - 2, -1, -1):
        for v in range(n):
            if not reached[t, v]:
                continue
            known = before[t, v]
            room = popcount(known)
            most = 0
            for e in range(succ_begin[v], succ_begin[v + 1]):
                u = succ[e]
                most += end[t + 1, u] - begin[t + 1, u]
            c_live = np.empty(most, np.uint64)
            c_extra = np.empty(most, np.int64)
            m = 0
            for e in range(succ_begin[v], succ_begin[v + 1]):
                u = succ[e]
                found = masks[t + 1, u]
                for s in range(begin[t + 1, u], end[t + 1, u]):
                    merged = all_live[s] | found
                    kept = merged & known
                    extra = all_dead[s] + popcount(merged) - popcount(kept)
                    if room + extra >= value:
                        c_live[m] = kept
                        c_extra[m] = extra
                        m += 1
            if m == 0:
                continue
            # One entry per L, its largest d (the Python bucket).
            order = np.argsort(c_live[:m], kind="mergesort")
            b_live = np.empty(m, np.uint64)
            b_extra = np.empty(m, np.int64)
            b_key = np.empty(m, np.int64)
            size = 0
            k = 0
            while k < m:
                lf = c_live[order[k]]
                best = c_extra[order[k]]
                k += 1
                while k < m and c_live[order[k]] == lf:
                    best = max(best, c_extra[order[k]])
                    k += 1
                b_live[size] = lf
                b_extra[size] = best
                b_key[size] = (best + popcount(lf)) * _PACK + best
                size += 1
            # Already ascending by L: stably by key, read backwards = descending (key, L).
            ranked = np.argsort(b_key[:size], kind="mergesort")
            front = np.empty(size, np.int64)
            size_front = 0
            for z in range(size - 1, -1, -1):
                q = ranked[z]
                lf = b_live[q]
                d = b_extra[q]
                dominated = False
                for f in range(size_front):
                    o = front[f]
                    if _dominates(b_extra[o], b_live[o], d, lf):
                        dominated = True
                        break
                if not dominated:
                    front[size_front] = q
                    size_front += 1
            if count + size_front > all_live.size:
                all_live = _grown(all_live, count + size_front)
                all_dead = _grown(all_dead, count + size_front)
            begin[t, v] = count
            for f in range(size_front):
                all_live[count] = b_live[front[f]]
                all_dead[count] = b_extra[front[f]]
                count += 1
            end[t, v] = count
    on = end > begin
    return on, begin, end, all_live[:count], all_dead[:count]
