"""Stage ``stiction_plots``: one object's stiction manifold, and bound against true force (SPEC B).

Reads ``datasets/<task>/stiction.parquet`` and the pile tables; writes under
``datasets/<task>/plots/``:

- ``manifold.png`` and ``manifold.csv`` (a DVC plot): the unperturbed Newtonian manifold
  ``d(u)`` (N) of one object over ``directions`` Fibonacci directions, in force space
  (world axes at the COM), with the extraction vector of the stiction table. Directions
  that never move the object are drawn at ``cap_factor`` times the median distance and
  flagged ``capped``. The object: ``episode`` / ``object`` in params, or by default the
  object of the first pile with the most loads on it (the most interesting manifold);
- ``bound_vs_true.png`` and ``bound_vs_true.csv`` (a DVC plot): the bound against the
  pull-test force for every checked object, with the line bound = true.

Recipe: ``outcome run stiction_plots --task piles``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.csv as pacsv
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from pipeline.artefacts import read_parquet
from pipeline.atomic import atomic_path
from pipeline.errors import InputError
from pipeline.stage import StageContext
from schemas.stiction import CHECKED_PULLS, STICTION_V2
from stages.piles.params import StictionPlotsParams
from stages.piles.stiction import ok_piles
from stages.stiction.directions import fibonacci_sphere
from stages.stiction.graph import WrenchGraph
from stages.stiction.manifold import stiction_distances
from stages.tasks import TASKS
from stages.tasks.piles.contacts import graph_inputs
from stages.tasks.piles.task import final_scene

STAGE = "stiction_plots"


def _pick(table: pa.Table, params: StictionPlotsParams) -> tuple[int, int]:
    rows = table.to_pylist()
    if not rows:
        raise InputError("stiction table is empty: no ok pile to draw")
    if params.episode >= 0:
        mine = [r for r in rows if r["episode"] == params.episode]
        if not mine:
            raise InputError(f"stiction_plots.episode = {params.episode}: no such ok pile in the stiction table")
        if params.object >= 0:
            if not any(r["object"] == params.object for r in mine):
                raise InputError(f"stiction_plots.object = {params.object}: pile {params.episode} has no such object")
            return params.episode, params.object
        best = max(mine, key=lambda r: (r["n_loads"], r["net_weight_n"]))
        return best["episode"], best["object"]
    best = max(rows, key=lambda r: (r["n_loads"], -r["episode"], r["net_weight_n"]))
    return best["episode"], best["object"]


def manifold_points(ctx: StageContext, episode: int, obj: int, params: StictionPlotsParams) -> tuple[pa.Table, float]:
    """The drawn manifold (columns of ``manifold.csv``) and its cap (N)."""
    task = TASKS.get(ctx.task)
    piles = ok_piles(read_parquet(ctx.paths.episodes_table, task.episode_schema),
                     read_parquet(ctx.paths.objects_table, task.object_schema))
    ep, objects = next(p for p in piles if int(p[0]["episode"]) == episode)
    model, data = final_scene(ep, objects, ctx.params.simulate.physics)
    stiction = ctx.params.stiction
    bodies, contacts, _ = graph_inputs(model, data, len(objects), stiction.side_tolerance, stiction.near_contact_m)
    problem = WrenchGraph(bodies, contacts, sharing=stiction.sharing).problem(f"o{obj}")
    dirs = fibonacci_sphere(params.directions)
    d = stiction_distances(problem, dirs)
    finite = d[np.isfinite(d) & (d > 0)]
    cap = params.cap_factor * float(np.median(finite)) if finite.size else 1.0
    shown = np.minimum(d, cap)
    table = pa.table({
        "azimuth_deg": np.degrees(np.arctan2(dirs[:, 1], dirs[:, 0])),
        "elevation_deg": np.degrees(np.arcsin(np.clip(dirs[:, 2], -1, 1))),
        "distance_n": shown, "capped": ~(d < cap),
        "x_n": shown * dirs[:, 0], "y_n": shown * dirs[:, 1], "z_n": shown * dirs[:, 2],
    })
    return table, cap


def _manifold_png(path, table: pa.Table, row: dict, title: str) -> None:
    """Left: the manifold in force space (3-D). Right: its section by the vertical plane
    through the extraction vector (directions within 12 degrees of it), as in the
    thesis' planar figures: the set of forces that do not move the object is the inside."""
    fig = Figure(figsize=(11.0, 5.2))
    FigureCanvasAgg(fig)
    fig.suptitle(title, fontsize=10)
    x, y, z = (table.column(c).to_numpy() for c in ("x_n", "y_n", "z_n"))
    capped = table.column("capped").to_numpy(zero_copy_only=False)
    dist = table.column("distance_n").to_numpy()
    u = np.array([row["extraction_x"], row["extraction_y"], row["extraction_z"]])
    v = row["extraction_force_n"] * u
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    art = ax.scatter(x[~capped], y[~capped], z[~capped], c=dist[~capped], cmap="viridis", s=6, alpha=0.6)
    ax.scatter(x[capped], y[capped], z[capped], c="lightgrey", s=3, label="never moves (capped)")
    ax.quiver(0, 0, 0, *v, color="red", linewidth=3, arrow_length_ratio=0.15, label="extraction vector")
    reach = float(np.max(np.abs(np.concatenate([x, y, z])))) if len(x) else 1.0
    for setter in (ax.set_xlim, ax.set_ylim, ax.set_zlim):
        setter(-reach, reach)
    ax.set_box_aspect((1, 1, 1))
    ax.set_xlabel("f_x (N)")
    ax.set_ylabel("f_y (N)")
    ax.set_zlabel("f_z (N)")
    ax.legend(loc="upper left", fontsize=7)
    fig.colorbar(art, ax=ax, shrink=0.6, pad=0.15, label="d(u) (N)")
    # The vertical plane through u: horizontal axis h along u's horizontal part.
    h = np.array([u[0], u[1], 0.0])
    h = h / np.linalg.norm(h) if np.linalg.norm(h) > 1e-9 else np.array([1.0, 0.0, 0.0])
    normal = np.cross(h, [0.0, 0.0, 1.0])
    pts = np.column_stack([x, y, z])
    norms = np.maximum(np.linalg.norm(pts, axis=1), 1e-12)
    near = np.abs(pts @ normal) / norms < math.sin(math.radians(12.0))
    a, b = pts @ h, pts[:, 2]
    order = np.argsort(np.arctan2(b[near], a[near]))
    ax2 = fig.add_subplot(1, 2, 2)
    ax2.plot(a[near][order], b[near][order], "-", color="tab:blue", linewidth=1, label="manifold d(u)")
    ax2.scatter(a[near & capped], b[near & capped], c="lightgrey", s=10, label="never moves (capped)")
    ax2.annotate("", xy=(v @ h, v[2]), xytext=(0, 0), arrowprops={"arrowstyle": "->", "color": "red", "lw": 2})
    ax2.plot([], [], color="red", label=f"extraction vector, {row['extraction_force_n']:.1f} N")
    ax2.axhline(0, color="k", linewidth=0.5)
    ax2.axvline(0, color="k", linewidth=0.5)
    ax2.set_aspect("equal", adjustable="datalim")
    ax2.set_xlabel("horizontal force along the extraction direction (N)")
    ax2.set_ylabel("f_z (N)")
    ax2.legend(fontsize=7, loc="lower left")
    fig.savefig(path, format="png", dpi=100)


def _bound_png(path, table: pa.Table) -> None:
    fig = Figure(figsize=(5.6, 5.0))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    true, bound = table.column("true_force_n").to_numpy(), table.column("bound_n").to_numpy()
    held = table.column("bound_held").to_numpy(zero_copy_only=False)
    ax.scatter(true[held], bound[held], s=8, c="tab:blue", label=f"bound held ({held.sum()})")
    ax.scatter(true[~held], bound[~held], s=14, c="tab:red", marker="x", label=f"bound failed ({(~held).sum()})")
    lo, hi = max(min(true.min(initial=1.0), bound.min(initial=1.0)), 0.1), max(true.max(initial=1.0), bound.max(initial=1.0))
    ax.plot([lo, hi], [lo, hi], "k--", linewidth=1, label="bound = true")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("true extraction force, pull test (N)")
    ax.set_ylabel("predicted bound (N)")
    ax.legend(fontsize=8)
    fig.savefig(path, format="png", dpi=110)


def _write(path, writer) -> None:
    with atomic_path(path) as tmp:
        writer(tmp)


def run(ctx: StageContext) -> dict[str, Any]:
    params: StictionPlotsParams = ctx.params.stiction_plots
    stiction = read_parquet(ctx.paths.stiction_table, STICTION_V2)
    episode, obj = _pick(stiction, params)
    row = next(r for r in stiction.to_pylist() if r["episode"] == episode and r["object"] == obj)
    manifold, cap = manifold_points(ctx, episode, obj, params)
    out = ctx.paths.plots_dir
    title = (f"pile {episode}, object {obj} ({row['shape']}, {row['mass_kg']:.1f} kg, {row['n_loads']} loads): "
             f"extraction {row['extraction_force_n']:.1f} +- {row['extraction_force_std_n']:.1f} N")
    _write(out / "manifold.csv", lambda p: pacsv.write_csv(manifold, p))
    _write(out / "manifold.png", lambda p: _manifold_png(p, manifold, row, title))
    keep = [r["pull_status"] in CHECKED_PULLS for r in stiction.to_pylist()]
    checked = stiction.filter(pa.array(keep, pa.bool_())).select(
        ["episode", "object", "shape", "true_force_n", "bound_n", "bound_held"])
    _write(out / "bound_vs_true.csv", lambda p: pacsv.write_csv(checked, p))
    _write(out / "bound_vs_true.png", lambda p: _bound_png(p, checked))
    held = sum(checked.column("bound_held").to_pylist())
    return {"manifold of": f"pile {episode} object {obj}", "manifold cap (N)": round(cap, 2),
            "checked objects": checked.num_rows, "bound held": held,
            "bound held share": round(held / max(checked.num_rows, 1), 4) if math.isfinite(held) else 0.0,
            "written to": str(out)}

