"""The algorithms, their variants, and their parameters as JSON Schema."""

from __future__ import annotations

from fastapi import APIRouter

from planners import ALGORITHMS, get_algorithm
from planners.params import describe_params

from ..schemas import AlgorithmInfo, Kinematics

router = APIRouter(tags=["algorithms"])


@router.get(
    "/algorithms",
    response_model=list[AlgorithmInfo],
    summary="List algorithms",
    description="Each algorithm's variants and the bounds of its `params` (exactly what POST /plan checks).",
)
async def list_algorithms() -> list[AlgorithmInfo]:
    out = []
    for name in ALGORITHMS:
        try:
            spec = get_algorithm(name)
            out.append(
                AlgorithmInfo(
                    name=name,
                    available=True,
                    variants=list(spec.variants),
                    default_variant=spec.default_variant,
                    params=describe_params(spec.params),
                )
            )
        except (ImportError, SyntaxError):
            out.append(
                AlgorithmInfo(
                    name=name,
                    available=False,
                    variants=[],
                    default_variant=None,
                    params={},
                )
            )
    out.append(_hybrid())
    return out


def _hybrid() -> AlgorithmInfo:
    """Hybrid-A* (planners.vehicles): its search params, and the vehicle it takes (``kinematics``)."""
    try:
        from planners.vehicles.params import HybridParams
    except (ImportError, SyntaxError):
        return AlgorithmInfo(name="hybrid", available=False, variants=[], default_variant=None, params={})
    return AlgorithmInfo(
        name="hybrid",
        available=True,
        variants=[None],
        default_variant=None,
        params=describe_params(HybridParams),
        kinematics=Kinematics.model_json_schema(),
    )
