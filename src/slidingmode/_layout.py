"""The parameter layout shared by the kernels that evaluate one transcendental per group of
terms (the reference's exponentials, grouped by rate; the disturbance's sines, grouped by
frequency and phase)."""

from __future__ import annotations

from collections.abc import Iterable


def grouped_terms(terms: Iterable[tuple[tuple[float, ...], float, float]]) -> list[float]:
    """``terms`` given as ``(key, joint, coefficient)``, grouped by ``key`` in order of first
    appearance, as ``n_groups, (*key, n_terms, (joint, coefficient) * n_terms) * n_groups``
    (each group's terms in their given order)."""
    groups: dict[tuple[float, ...], list[tuple[float, float]]] = {}
    for key, joint, coefficient in terms:
        groups.setdefault(key, []).append((joint, coefficient))
    p = [float(len(groups))]
    for key, members in groups.items():
        p += [*key, float(len(members))]
        for joint, coefficient in members:
            p += [joint, coefficient]
    return p
