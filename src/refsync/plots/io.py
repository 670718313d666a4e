"""Saving figures atomically, and a command's set of figures on two cores."""
from __future__ import annotations

import os
from pathlib import Path

from .. import forked
from ..results.io import atomic_path

# REFSYNC_PLOT_FORK=1 renders a share of the figures in a forked child whatever the load, 0
# never (then every figure is rendered here, in the order given).
FORK_SWITCH = "REFSYNC_PLOT_FORK"


def save_figure(fig, path, dpi: int = 120) -> Path:
    import matplotlib.pyplot as plt
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi, format=path.suffix.lstrip(".") or "png")
    plt.close(fig)
    return path


def share_out(jobs) -> tuple[list, list]:
    """Two shares of ``jobs`` ((name, build, cost) triples) with about equal total cost
    (longest first, each to the lighter share), each in the order given."""
    load = [0.0, 0.0]
    owner = {}
    for i in sorted(range(len(jobs)), key=lambda i: -jobs[i][2]):
        side = 0 if load[0] <= load[1] else 1
        owner[i] = side
        load[side] += jobs[i][2]
    return ([j for i, j in enumerate(jobs) if owner[i] == 0],
            [j for i, j in enumerate(jobs) if owner[i] == 1])


def _render(jobs, out_dir: Path, dpi: int) -> None:
    for name, build, _cost in jobs:
        save_figure(build(), out_dir / name, dpi=dpi)


def _remove_parts(jobs, out_dir: Path) -> None:
    """Remove the temporary files (:func:`refsync.results.io.atomic_path`) that a stopped
    child may have left for ``jobs``' files."""
    for name, _build, _cost in jobs:
        for part in out_dir.glob(f".{name}.*.part"):
            try:
                os.unlink(part)
            except OSError:
                pass


def save_figures(jobs, out_dir, dpi: int = 120) -> dict[str, Path]:
    """Build and save figures: ``jobs`` is a list of (file name, function returning a
    matplotlib Figure, cost: its rendering time in any unit, to share the work out). Returns
    {name: path} in the order given.

    Rendering holds the GIL, so where a second core is free (:mod:`refsync.forked`) a forked
    child renders about half of them (:func:`share_out`) while this process renders the
    rest; if the child fails, this process renders its share too. Every file is written
    atomically, by one process or the other, with the same bytes either way
    (``tests/test_plots_io.py``). ``REFSYNC_PLOT_FORK`` (:data:`FORK_SWITCH`): ``0`` never
    forks, ``1`` forks whatever the load."""
    out_dir = Path(out_dir)
    jobs = list(jobs)
    mine, theirs = share_out(jobs)
    child = forked.fork_call(_render, theirs, out_dir, dpi, switch_env=FORK_SWITCH) \
        if mine and theirs else forked.Child(None)
    if not child.active:
        _render(jobs, out_dir, dpi)
    else:
        with child:
            _render(mine, out_dir, dpi)
            child.wait()
        if not child.succeeded:
            _remove_parts(theirs, out_dir)
            _render(theirs, out_dir, dpi)
    return {name: out_dir / name for name, _build, _cost in jobs}
