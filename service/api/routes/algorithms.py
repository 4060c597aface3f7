"""The algorithms, their variants, and their parameters as JSON Schema."""

from __future__ import annotations

from fastapi import APIRouter

from planners import ALGORITHMS, get_algorithm
from planners.params import describe_params

from ..schemas import AlgorithmInfo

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
    return out
