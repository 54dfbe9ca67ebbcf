"""Monte Carlo: sample the inputs and the evidence's errors, refit every sample, percentiles.

Each sample draws the case's uncertain inputs from their distributions and each evidence
item's error from its sigma (:mod:`crash_analysis.core.reconstruct.sampling`), then is
**refitted**: the unknowns that explain that sample's evidence under that sample's inputs.
Refitting, not propagating the covariance, because rest positions are far from linear in the
speeds (distance grows with speed squared, a spin starts or not) and the inputs' spread (a
road friction of 0.7 or 0.9) moves the answer more than a linearisation around the fit
captures. The refit is Gauss-Newton from the best fit, for all samples of a chunk at once:
per iteration one batch call of the forward model for the Jacobian's k columns plus the
current point (forward differences, the run-out at the polish tolerances) and one for the
step, halved up to MAX_HALVINGS times where it does not lower a sample's cost; a sample
stops when its step is below STEP_TOLERANCE of the bounds or after MAX_ITERATIONS. It finds
the minimum of the basin the best fit lies in: when the fit warns that the answer is not
unique, the percentiles describe that basin only.

Percentiles (5, 50, 95; numpy's linear interpolation) over the valid samples (inputs
physical, the impact solved, converged) of the speeds, delta-V, EES, the dissipated energy and
every unknown. The same seed and chunk size give bit-identical results: the chunks are
independent (their own generators, row-wise arithmetic).
"""

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from crash_analysis.core.reconstruct.evidence import INVALID_RESIDUAL
from crash_analysis.core.reconstruct.forward import Outcome
from crash_analysis.core.reconstruct.sampling import Chunk, CHUNK_SAMPLES, chunks, draw
from crash_analysis.reconstruct.fit import FitResult, POLISH_TOLERANCE_SCALE, Problem


MAX_ITERATIONS = 10
MAX_HALVINGS = 4
STEP_TOLERANCE = 1e-5  # of the bounds: 2.5e-4 m/s on bounds 25 m/s wide
JACOBIAN_STEP = 1e-4  # forward-difference step, a fraction of the bounds
PERCENTILES = (5, 50, 95)


@dataclass(frozen=True)
class MonteCarloResult:
    """The samples (columns of length N) and their percentiles by quantity."""

    samples: int
    seed: int
    chunk_samples: int
    columns: dict[str, np.ndarray]
    percentiles: dict[str, dict[str, float]]

    @property
    def valid(self) -> np.ndarray:
        """Return which samples count (N,) bool."""
        return self.columns['valid']


# How the chunks are refitted: map(refit_chunk, chunks, shared, done) -> the chunks' columns in
# chunk order, calling done(i) as chunk i finishes. The default is a loop in this process;
# crash_analysis.batch.tasks maps them over Ray workers.
ChunkMap = Callable[
    [Callable[[Chunk, Any], dict[str, np.ndarray]], list[Chunk], Any, Callable[[int], None]],
    list[dict[str, np.ndarray]],
]


def monte_carlo(
    result: FitResult,
    samples: int,
    seed: int,
    *,
    chunk_samples: int = CHUNK_SAMPLES,
    progress: Callable[[int], None] | None = None,
    map_chunks: ChunkMap | None = None,
) -> MonteCarloResult:
    """Refit `samples` seeded samples around a fit; see the module.

    `map_chunks` runs the chunks elsewhere (Ray workers); each chunk depends only on the fit and
    its own seed, so the samples and percentiles are bit-identical to the local loop's.
    """
    work = list(chunks(samples, seed, chunk_samples))

    def done(index: int) -> None:
        if progress is not None:
            progress(len(work[index]))

    shared = (result.problem, result.best.theta)
    parts = (map_chunks or _map_here)(refit_chunk, work, shared, done)
    columns = {name: np.concatenate([part[name] for part in parts]) for name in parts[0]}
    return MonteCarloResult(
        samples=samples,
        seed=seed,
        chunk_samples=chunk_samples,
        columns=columns,
        percentiles=percentiles(result.problem, columns),
    )


def quantities(problem: Problem) -> list[str]:
    """Return the names of the quantities the percentiles are given for."""
    names = []
    for vehicle_id in problem.case.vehicle_ids:
        names += [f'{vehicle_id}.{q}' for q in ('speed_mps', 'delta_v_mps', 'ees_mps')]
    names.append('dissipated_j')
    names += [name for name in problem.names if name not in names]
    return names


def percentiles(problem: Problem, columns: dict[str, np.ndarray]) -> dict[str, dict[str, float]]:
    """Return p05, p50, p95 of every quantity over the valid samples (NaN if none is)."""
    valid = columns['valid']
    out = {}
    for name in quantities(problem):
        values = columns[name][valid]
        if values.size:
            p = np.percentile(values, PERCENTILES)
            out[name] = {f'p{q:02d}': float(v) for q, v in zip(PERCENTILES, p, strict=True)}
        else:
            out[name] = {f'p{q:02d}': float('nan') for q in PERCENTILES}
    return out


def refit_chunk(chunk: Chunk, shared: tuple[Problem, np.ndarray]) -> dict[str, np.ndarray]:
    """Return :func:`run_chunk` of a chunk; `shared` is (problem, best fit) (a task's form)."""
    problem, theta_hat = shared
    return run_chunk(problem, theta_hat, chunk)


def _map_here(
    function: Callable[[Chunk, Any], dict[str, np.ndarray]],
    work: list[Chunk],
    shared: Any,
    done: Callable[[int], None],
) -> list[dict[str, np.ndarray]]:
    parts = []
    for index, chunk in enumerate(work):
        parts.append(function(chunk, shared))
        done(index)
    return parts


def run_chunk(problem: Problem, theta_hat: np.ndarray, chunk: Chunk) -> dict[str, np.ndarray]:
    """Draw and refit one chunk's samples; return its columns (see :func:`columns_of`)."""
    inputs, noise = draw(problem.case, chunk, len(problem.items))
    n, k = len(chunk), theta_hat.size
    model = problem.model.with_tolerance(POLISH_TOLERANCE_SCALE)
    low, high = problem.bounds[:, 0], problem.bounds[:, 1]
    span = problem.span
    theta = np.repeat(theta_hat[None, :], n, axis=0)

    def evaluate(rows: np.ndarray, th: np.ndarray) -> tuple[np.ndarray, Outcome]:
        sub = {name: values[rows] for name, values in inputs.items()}
        return problem.evaluate(th, sub, noise=noise[rows], model=model)

    everyone = np.arange(n)
    scaled, outcome = evaluate(everyone, theta)
    cost = np.sum(scaled * scaled, axis=1)
    cols = columns_of(problem, outcome, theta, inputs, cost)
    failed = scaled[:, 0] == INVALID_RESIDUAL
    active = np.flatnonzero(~failed)
    iterations = np.zeros(n, dtype=np.int64)
    for _ in range(MAX_ITERATIONS):
        if active.size == 0:
            break
        m = active.size
        base = theta[active]
        h = JACOBIAN_STEP * span
        stencil = np.repeat(base[None], k, axis=0)  # (k, m, k)
        for j in range(k):
            stencil[j, :, j] = np.where(
                base[:, j] + h[j] <= high[j], base[:, j] + h[j], base[:, j] - h[j]
            )
        stacked, _ = evaluate(np.tile(active, k), stencil.reshape(k * m, k))
        r0 = scaled[active]  # (m, R)
        jac = np.empty((m, r0.shape[1], k))
        for j in range(k):
            width = stencil[j, :, j] - base[:, j]
            jac[:, :, j] = (stacked[j * m : (j + 1) * m] - r0) / width[:, None]
        normal = np.einsum('mri,mrj->mij', jac, jac)
        gradient = np.einsum('mri,mr->mi', jac, r0)
        damping = 1e-12 * np.trace(normal, axis1=1, axis2=2)[:, None, None] * np.eye(k)
        step = -np.linalg.solve(normal + damping, gradient[..., None])[..., 0]
        step = np.where(np.isfinite(step), step, 0.0)
        improved = np.zeros(m, dtype=bool)
        alpha = np.ones(m)
        pending = np.arange(m)
        for _ in range(MAX_HALVINGS + 1):
            trial = np.clip(base[pending] + alpha[pending, None] * step[pending], low, high)
            rows = active[pending]
            s_trial, o_trial = evaluate(rows, trial)
            c_trial = np.sum(s_trial * s_trial, axis=1)
            better = c_trial < cost[rows]
            accepted = pending[better]
            if accepted.size:
                idx = active[accepted]
                theta[idx] = trial[better]
                scaled[idx] = s_trial[better]
                cost[idx] = c_trial[better]
                chosen = np.flatnonzero(better)
                fresh = columns_of(
                    problem,
                    _take(o_trial, chosen),
                    trial[better],
                    _sub(inputs, idx),
                    c_trial[better],
                )
                for name, values in fresh.items():
                    cols[name][idx] = values
                improved[accepted] = True
            pending = pending[~better]
            alpha[pending] *= 0.5
            if pending.size == 0:
                break
        iterations[active] += 1
        moved = np.max(np.abs(alpha[:, None] * step) / span, axis=1)
        done = ~improved | (moved < STEP_TOLERANCE)
        active = active[~done]
    cols['valid'] = cols['valid'] & ~failed
    cols['iterations'] = iterations
    cols['sample'] = np.arange(chunk.start, chunk.stop)
    return cols


def columns_of(
    problem: Problem,
    outcome: Outcome,
    theta: np.ndarray,
    inputs: dict[str, np.ndarray],
    cost: np.ndarray,
) -> dict[str, np.ndarray]:
    """Return the CSV columns of rows: valid, unknowns, drawn inputs, outcomes, cost."""
    cols: dict[str, np.ndarray] = {'valid': outcome.valid.copy()}
    for j, name in enumerate(problem.names):
        cols[name] = theta[:, j].copy()
    for name, values in inputs.items():
        cols[name] = np.asarray(values, dtype=float).copy()
    for k, vehicle_id in enumerate(problem.case.vehicle_ids):
        cols[f'{vehicle_id}.speed_mps'] = np.hypot(*outcome.velocity_before_mps[:, k].T)
        cols[f'{vehicle_id}.delta_v_mps'] = outcome.delta_v_mps[:, k].copy()
        cols[f'{vehicle_id}.ees_mps'] = outcome.ees_mps[:, k].copy()
        cols[f'{vehicle_id}.rest_x_m'] = outcome.rest_position_m[:, k, 0].copy()
        cols[f'{vehicle_id}.rest_y_m'] = outcome.rest_position_m[:, k, 1].copy()
        cols[f'{vehicle_id}.rest_yaw_rad'] = outcome.rest_yaw_rad[:, k].copy()
    cols['dissipated_j'] = outcome.dissipated_j.copy()
    cols['cost'] = np.asarray(cost, dtype=float).copy()
    return cols


def _take(outcome: Outcome, rows: np.ndarray) -> Outcome:
    fields: dict[str, Any] = {}
    for name in Outcome.__dataclass_fields__:
        value = getattr(outcome, name)
        fields[name] = {k: v[rows] for k, v in value.items()} if name == 'inputs' else value[rows]
    return Outcome(**fields)


def _sub(inputs: dict[str, np.ndarray], rows: np.ndarray) -> dict[str, np.ndarray]:
    return {name: values[rows] for name, values in inputs.items()}
