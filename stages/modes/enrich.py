"""Stage ``enrich``: extra episodes where the rare modes arise, until every mode has its minimum.

Reads ``datasets/<task>/modes/`` (the nominal placements' modes and the catalogue) and
``features.parquet``. It learns where each mode arises over the values the task's sampler
draws (``Task.drawn_placements``) and, in rounds, screens candidate episodes of the stream
``<task>.enrich`` with the proposal of :mod:`stages.modes.proposal`, simulates the ones it
keeps with the task's own code (:func:`stages.tasks.episodes.simulate_shard`, through the
dask runner), judges and featurises them, and gives each failure the mode of the nearest
nominal failure within the catalogue's ``eps`` (else ``noise``). It stops when every mode
has ``enrich.min_images_per_mode`` training and ``enrich.min_validation_per_mode``
validation images (nominal plus extra), or after ``enrich.max_episodes`` extra episodes; a
mode left short is named in the summary (and fails the stage with ``enrich.strict``).

Writes ``datasets/<task>/enriched/``: ``shard-NNNNN.mcap``, ``episodes.parquet`` and
``objects.parquet`` (the task's schemas, episode ids from
:data:`pipeline.runner.ENRICHED_FIRST_EPISODE`), ``features.parquet``, ``modes.parquet``
(:data:`schemas.modes.MODES_V1`), ``proposal.parquet`` (acceptance and importance weight of
every extra episode, :data:`schemas.modes.ENRICH_PROPOSAL_V1`) and ``summary.json``
(:mod:`stages.modes.enrich_summary`). The nominal dataset is not touched, and the extra
episodes are the same whatever the worker count.

Recipe: ``outcome run enrich --task cuboid_placement_single``; then ``outcome modes cuboid_placement_single``.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pyarrow as pa

from pipeline.artefacts import read_parquet, write_parquet
from pipeline.atomic import staged_dir, write_bytes_atomic
from pipeline.errors import StageError
from pipeline.params import params_hash
from pipeline.provenance import Provenance, file_digest
from pipeline.runner import ENRICHED_FIRST_EPISODE, Shard, episode_rng, run_shards
from pipeline.stage import StageContext
from schemas.modes import ENRICH_PROPOSAL_V1, MODES_V1, NOISE, SUCCESS
from stages.models.split import validation_mask
from stages.modes import proposal
from stages.modes.catalogue import read_catalogue
from stages.modes.enrich_summary import summarise, write_summary
from stages.modes.params import EnrichParams
from stages.tasks import TASKS
from stages.tasks.episodes import simulate_shard

STAGE = "enrich"
PILOT_CANDIDATES = 2000  # screened first in every round to set the reference score, then skipped (at most)
BLOCK_CANDIDATES = 5000  # screened at a time


def stream(task: str) -> str:
    """The seed stream of the task's extra episodes (candidate ``k``: ``episode_rng(seed, stream, k)``)."""
    return f"{task}.enrich"


@dataclass(frozen=True, eq=False)
class CandidateShard(Shard):
    """Kept candidates of one round, simulated together (``start``/``stop`` index the round's list)."""

    candidates: tuple[int, ...] = ()

    @property
    def episodes(self) -> tuple[int, ...]:
        return self.candidates

    def describe(self) -> str:
        return f"shard {self.index} (candidates {self.candidates[0]}..{self.candidates[-1]})"


@dataclass
class Placements:
    """Judged placements so far (nominal, then extra): drawn values, mode, side of the split, weight."""

    x: list[np.ndarray] = field(default_factory=list)
    modes: list[str] = field(default_factory=list)
    validation: list[bool] = field(default_factory=list)

    def add(self, x: np.ndarray, modes: list[str], validation: list[bool]) -> None:
        self.x.append(x)
        self.modes.extend(modes)
        self.validation.extend(validation)

    def matrix(self) -> np.ndarray:
        return np.concatenate(self.x) if self.x else np.zeros((0, 0))

    def counts(self, mode: str) -> tuple[int, int]:
        """(training, validation) placements of ``mode``."""
        inside = np.asarray(self.modes, dtype=object) == mode
        val = np.asarray(self.validation, dtype=bool)
        return int((inside & ~val).sum()), int((inside & val).sum())


def _missing(placements: Placements, needed: list[str], p: EnrichParams) -> dict[str, float]:
    """Extra placements still missing per mode, for its training and validation minimum alike."""
    out = {}
    for mode in needed:
        train, val = placements.counts(mode)
        out[mode] = max(0.0, (p.min_images_per_mode - train) / (1 - p.validation_share),
                        (p.min_validation_per_mode - val) / p.validation_share)
    return out


def _screen(ctx: StageContext, model: proposal.ModeModel, columns: list[str], weights: dict[str, float],
            first: int, count: int) -> np.ndarray:
    """Scores of the candidates ``first .. first + count - 1``."""
    task, tparams, seed = TASKS.get(ctx.task), ctx.task_params, ctx.params.simulate.seed
    rows, owner = [], []
    for i in range(count):
        for values in proposal.drawn_values(task, tparams, seed, stream(ctx.task), first + i).values():
            rows.append(values)
            owner.append(i)
    return proposal.scores(model, proposal.as_matrix(rows, columns), np.asarray(owner, dtype=int), count, weights)


def _round(ctx: StageContext, model: proposal.ModeModel, columns: list[str], weights: dict[str, float],
           first: int, budget: int) -> tuple[list[tuple[int, float]], float, int, float]:
    """One round's kept candidates ``[(k, a(x))]``, ``Z``, the next candidate index and the reference score."""
    p: EnrichParams = ctx.params.enrich
    n_pilot = min(PILOT_CANDIDATES, max(100, p.candidates_per_round // 25))
    pilot = _screen(ctx, model, columns, weights, first, n_pilot)
    reference = float(np.quantile(pilot, 1 - min(1.0, p.round_episodes / p.candidates_per_round)))
    start = k = first + n_pilot
    kept: list[tuple[int, float]] = []
    total = 0.0
    while len(kept) < budget and k - start < p.candidates_per_round:
        count = min(BLOCK_CANDIDATES, p.candidates_per_round - (k - start))
        a = proposal.acceptance(_screen(ctx, model, columns, weights, k, count), reference, p.min_acceptance)
        for i in range(count):
            total += a[i]
            u = episode_rng(ctx.params.simulate.seed, stream(ctx.task) + ".accept", k + i).random()
            if u < a[i]:
                kept.append((k + i, float(a[i])))
                if len(kept) == budget:
                    count = i + 1
                    break
        k += count
    return kept, total / max(k - start, 1), k, reference


def run(ctx: StageContext) -> dict[str, Any]:
    task = TASKS.get(ctx.task)
    p: EnrichParams = ctx.params.enrich
    sim, train = ctx.params.simulate, ctx.params.train
    paths = ctx.paths
    features = read_parquet(paths.features, task.features_schema)
    nominal = read_parquet(paths.modes_dir / "modes.parquet", MODES_V1)
    catalogue = read_catalogue(paths.modes_dir / "modes.json")
    inputs = {str(f.relative_to(ctx.root)): file_digest(f)
              for f in (paths.features, paths.modes_dir / "modes.parquet", paths.modes_dir / "modes.json")}
    provenance = Provenance("", 0, STAGE, params_hash(p, sim.content_fields(), ctx.task_params.scene(), {
        "validation_share": train.validation_share, "split_seed": train.split_seed}), inputs)
    if task.drawn_placements is None:
        raise StageError(f"task {ctx.task!r} declares no drawn_placements: enrich cannot screen its candidates")

    episodes, objects = nominal.column("episode").to_pylist(), nominal.column("object").to_pylist()
    drawn = {e: proposal.drawn_values(task, ctx.task_params, sim.seed, ctx.task, e) for e in sorted(set(episodes))}
    columns = sorted(next(iter(drawn.values()))[objects[0]]) if episodes else []
    placements = Placements()
    placements.add(proposal.as_matrix([drawn[e][o] for e, o in zip(episodes, objects)], columns),
                   nominal.column("mode").to_pylist(),
                   validation_mask(np.asarray(episodes), train.validation_share, train.split_seed).tolist())
    needed = proposal.needed_modes(placements.modes)
    nominal_share = {m: placements.modes.count(m) / max(len(placements.modes), 1) for m in needed}
    z_nominal, z_modes, eps = _nominal_failures(features, nominal, catalogue)

    model = proposal.ModeModel(p.seed)
    rounds: list[dict] = []
    tables: list[tuple[pa.Table, pa.Table, pa.Table, pa.Table, pa.Table]] = []
    next_candidate, shard_index, extra = 0, 0, 0
    with staged_dir(paths.enriched_dir) as out:
        while extra < p.max_episodes:
            missing = _missing(placements, needed, p)
            weights = proposal.mode_weights(missing, {m: _need(p) for m in missing}, nominal_share)
            if not weights:
                break
            model.fit(placements.matrix(), placements.modes)
            kept, mean_a, next_candidate, reference = _round(
                ctx, model, columns, weights, next_candidate, min(p.round_episodes, p.max_episodes - extra))
            rounds.append({"round": len(rounds), "kept": len(kept), "mean_acceptance": mean_a,
                           "reference_score": reference, "favoured": {m: round(w, 3) for m, w in sorted(weights.items())},
                           "next_candidate": next_candidate})
            if not kept:
                break
            ep, ob, mcaps = _simulate(ctx, [k for k, _ in kept], shard_index, provenance)
            for index, mcap in mcaps:
                write_bytes_atomic(out / f"shard-{index:05d}.mcap", mcap)
            shard_index += len(mcaps)
            extra += len(kept)
            feats = task.extract_features(ep, ob, ctx.params.features.bounds_tolerance_m)
            modes_table = _judge(feats, z_nominal, z_modes, eps, catalogue)
            ids = np.array([ENRICHED_FIRST_EPISODE + k for k, _ in kept])
            val_of = dict(zip(ids.tolist(), validation_mask(ids, train.validation_share, train.split_seed,
                                                            p.validation_share).tolist()))
            _add_extra(ctx, placements, modes_table, columns, val_of)
            tables.append((ep, ob, feats, modes_table, _proposal_table(kept, mean_a, len(rounds) - 1, val_of)))
        summary = summarise(ctx.task, p, needed, placements, tables, rounds, len(nominal))
        short = [m for m, row in summary["modes"].items() if not row["reached"]]
        if short and p.strict:  # raised inside staged_dir: nothing is written
            raise StageError(f"enrich.strict: mode(s) {', '.join(short)} missed their minimum within "
                             f"enrich.max_episodes = {p.max_episodes}: " + "; ".join(
                                 f"{m} {summary['modes'][m]['train']} training, {summary['modes'][m]['validation']} "
                                 "validation" for m in short))
        _write(out, task, tables, provenance)
        write_summary(out / "summary.json", summary)
    result: dict[str, Any] = {"extra episodes": extra, "rounds": len(rounds), "candidates screened": next_candidate}
    for mode, row in summary["modes"].items():
        result[f"mode {mode}"] = (f"{row['train']} training, {row['validation']} validation "
                                  f"({row['extra']} extra){'' if row['reached'] else ' SHORT'}")
    if short:
        result["short of the minimum"] = ", ".join(short)
    result["written to"] = str(paths.enriched_dir)
    return result


def _add_extra(ctx: StageContext, placements: Placements, modes_table: pa.Table, columns: list[str],
               val_of: dict[int, bool]) -> None:
    """Add a round's judged extra placements: their drawn values (drawn again from their seeds), modes and sides."""
    task, seed = TASKS.get(ctx.task), ctx.params.simulate.seed
    keys = list(zip(modes_table.column("episode").to_pylist(), modes_table.column("object").to_pylist()))
    rows = [proposal.drawn_values(task, ctx.task_params, seed, stream(ctx.task), e - ENRICHED_FIRST_EPISODE)[o]
            for e, o in keys]
    placements.add(proposal.as_matrix(rows, columns), modes_table.column("mode").to_pylist(), [val_of[e] for e, _ in keys])


def _need(p: EnrichParams) -> float:
    """Extra placements of a mode with none: its training and validation minimum alike."""
    return max(p.min_images_per_mode / (1 - p.validation_share), p.min_validation_per_mode / p.validation_share, 1.0)


def _failures(feats: pa.Table, catalogue: dict) -> tuple[np.ndarray, np.ndarray]:
    """The rows of ``feats`` that failed and their features standardised as the catalogue did."""
    rows = np.flatnonzero(~feats.column("success").to_numpy(zero_copy_only=False))
    columns = catalogue["features"]
    x = np.stack([feats.column(c).to_numpy(zero_copy_only=False).astype(float)[rows] for c in columns], axis=1) \
        if columns else np.zeros((len(rows), 0))
    scaler = catalogue["scaler"]
    return rows, (x - np.asarray(scaler["mean"])) / np.asarray(scaler["scale"])


def _nominal_failures(features: pa.Table, nominal: pa.Table, catalogue: dict) -> tuple[np.ndarray, list[str], float]:
    """The nominal failures standardised as the catalogue did, their modes, and DBSCAN's eps."""
    mode_of = dict(zip(zip(nominal.column("episode").to_pylist(), nominal.column("object").to_pylist()),
                       nominal.column("mode").to_pylist()))
    rows, z = _failures(features, catalogue)
    keys = list(zip(features.column("episode").to_pylist(), features.column("object").to_pylist()))
    modes = [mode_of.get(keys[i], NOISE) for i in rows]
    eps = float(catalogue["chosen"]["eps"]) if "chosen" in catalogue else 0.0
    return z, modes, eps


def _judge(feats: pa.Table, z_nominal: np.ndarray, z_modes: list[str], eps: float, catalogue: dict) -> pa.Table:
    """The modes table of extra placements: ``success``, or the nominal mode within eps, or ``noise``."""
    rows, z = _failures(feats, catalogue)
    modes = [SUCCESS] * feats.num_rows
    for i, mode in zip(rows, proposal.assign_modes(z_nominal, z_modes, eps, z)):
        modes[i] = mode
    return pa.table({"placement": feats.column("placement"), "episode": feats.column("episode"),
                     "object": feats.column("object"), "mode": pa.array(modes, pa.string())})


def _simulate(ctx: StageContext, candidates: list[int], first_shard: int, provenance: Provenance):
    """Simulate kept candidates through the runner: their tables and ``[(shard index, MCAP bytes)]``."""
    sim = ctx.params.simulate
    size = sim.shard_episodes
    shards = [CandidateShard(first_shard + i, j, min(j + size, len(candidates)), tuple(candidates[j:j + size]))
              for i, j in enumerate(range(0, len(candidates), size))]
    work = functools.partial(simulate_shard, task_name=ctx.task, task_params_=ctx.task_params, seed=sim.seed,
                             physics=sim.physics, provenance=provenance, stream=stream(ctx.task),
                             first_id=ENRICHED_FIRST_EPISODE)
    done = {shard.index: result for shard, result in run_shards(work, shards, ctx.runner, f"enrich {ctx.task}", ctx.console)}
    order = sorted(done)
    return (pa.concat_tables([done[i][0] for i in order]), pa.concat_tables([done[i][1] for i in order]),
            [(i, done[i][2]) for i in order])


def _proposal_table(kept: list[tuple[int, float]], mean_a: float, round_index: int, val_of: dict[int, bool]) -> pa.Table:
    ids = [ENRICHED_FIRST_EPISODE + k for k, _ in kept]
    a = np.array([a for _, a in kept])
    return pa.table({
        "episode": pa.array(ids, pa.int64()), "candidate": pa.array([k for k, _ in kept], pa.int64()),
        "round": pa.array([round_index] * len(kept), pa.int64()), "acceptance": pa.array(a, pa.float64()),
        "mean_acceptance": pa.array([mean_a] * len(kept), pa.float64()),
        "proposal_ratio": pa.array(a / mean_a, pa.float64()), "importance_weight": pa.array(mean_a / a, pa.float64()),
        "validation": pa.array([val_of[e] for e in ids], pa.bool_()),
    })


def _write(out, task, tables: list[tuple], provenance: Provenance) -> None:
    """The five tables of the extra episodes (empty ones when there are none)."""
    schemas = (task.episode_schema, task.object_schema, task.features_schema, MODES_V1, ENRICH_PROPOSAL_V1)
    names = ("episodes.parquet", "objects.parquet", "features.parquet", "modes.parquet", "proposal.parquet")
    for i, (name, schema) in enumerate(zip(names, schemas)):
        parts = [t[i] for t in tables]
        table = pa.concat_tables(parts) if parts else schema.arrow().empty_table()
        write_parquet(out / name, table.select(schema.column_names()).cast(schema.arrow()), schema, provenance)
