"""The layout shared by the kernels that evaluate one transcendental per group of terms (the
reference's exponentials, grouped by rate; the disturbance's sines, grouped by frequency and
phase).

A component's parameters come in two parts: its *layout*, a tuple of integers that fixes the
structure of the computation (how many groups, how many terms in each, on which joint), and its
*values*, the floats. The compiled loop holds the layout as a compile-time constant, so LLVM
unrolls the loops over groups and terms and keeps the joints' sums in registers; the values
stay run-time arguments, so runs that differ only in values share one compiled loop.
"""

from __future__ import annotations

from collections.abc import Iterable


def grouped_terms(terms: Iterable[tuple[tuple[float, ...], int, float]]) -> tuple[tuple[int, ...], list[float]]:
    """``terms`` given as ``(key, joint, coefficient)``, grouped by ``key`` in order of first
    appearance (each group's terms in their given order). Returns ``(layout, values)``:
    ``layout = (n_groups, (n_terms, joint * n_terms) * n_groups)`` and
    ``values = ((*key, coefficient * n_terms) * n_groups)``."""
    groups: dict[tuple[float, ...], list[tuple[int, float]]] = {}
    for key, joint, coefficient in terms:
        groups.setdefault(key, []).append((joint, coefficient))
    layout = [len(groups)]
    values: list[float] = []
    for key, members in groups.items():
        layout.append(len(members))
        layout += [joint for joint, _ in members]
        values += [*key, *(coefficient for _, coefficient in members)]
    return tuple(layout), values
