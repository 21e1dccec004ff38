"""Calibration pose planning: observability indices and their maximisation over a pool.

The identification Jacobian ``J`` of a pose set (`rmc.residuals.identification_jacobian`)
decides how well the set identifies the parameters. Its singular values on the *identifiable*
parameters (the structural keep mask, `rmc.identify.structural_identifiability`), with every
column divided by a scale fixed once from the candidate pool, give the observability indices
O1..O5 of Sun & Hollerbach ("Observability index selection for robot calibration", ICRA 2008).
The planner draws configurations the camera sees, precomputes one 6 x L block per candidate
(the information of any pose set is a sum of rank-6 terms of these), selects greedily and
refines by DETMAX-like exchange, and reports the plan against random sets of the same size.

One topic per module:

    indices.py     O1..O5 and kappa from singular values or information eigenvalues
    candidates.py  the one sampler of visible poses (planner and simulator); occlusion is a
                   callable that a scene supplies (``sim.poses.scene_occlusion``)
    pool.py        the candidates' scaled blocks and the information of a pose sequence
    search.py      greedy start, exchange, 2-opt ordering: `plan_poses`, `plans_for_sizes`
    figure.py      the kappa-vs-poses figure (the paper's Fig. 5): random baselines, the
                   figure's plans (`plans_for_curve`), the plot
    run.py         a planning run (`run_plan`, `plan_report`) and `planned_poses`
"""

from __future__ import annotations

from .candidates import NoUsableViewsError, Occlusion, random_configurations, sample_candidates
from .figure import (
    kappa_curve,
    kappa_of_prefixes,
    kappa_of_prefixes_batch,
    plans_for_curve,
    plot_kappa_vs_poses,
    random_indices,
    random_sequences,
)
from .indices import (
    INDICES,
    REPORT_KEYS,
    indices_from_singular_values,
    observability_indices,
)
from .pool import (
    CandidatePool,
    candidate_pool,
    jacobian_indices,
    sequence_indices,
    sequence_information,
    world_blocks,
)
from .run import PlanRun, PlanSettings, PlanSetup, plan_report, planned_poses, run_plan
from .search import (
    Plan,
    PlanOptions,
    one_blas_thread,
    plan_poses,
    plans_for_sizes,
    refine,
)

__all__ = ["INDICES", "REPORT_KEYS", "CandidatePool", "NoUsableViewsError", "Occlusion", "Plan",
           "PlanOptions", "PlanRun", "PlanSettings", "PlanSetup", "candidate_pool",
           "indices_from_singular_values", "jacobian_indices", "kappa_curve", "kappa_of_prefixes",
           "kappa_of_prefixes_batch", "one_blas_thread",
           "observability_indices", "plan_poses", "plan_report", "plans_for_curve",
           "plans_for_sizes", "planned_poses",
           "plot_kappa_vs_poses", "random_configurations", "random_indices", "random_sequences",
           "refine", "run_plan", "sample_candidates", "sequence_indices", "sequence_information",
           "world_blocks"]
