"""Path convertors that keep one route's ids out of another route's paths.

Without them ``/experiments/{id}`` also matches ``/experiments/x.csv`` and ``/maps/{id}``
matches ``/maps/upload``, so a method only the other route lacks is answered by the wrong
route (``DELETE /experiments/x.csv`` deleted experiment "x.csv", ``GET /maps/upload``
looked for map "upload") instead of 405 with the right ``Allow``.
"""

from __future__ import annotations

from starlette.convertors import Convertor, register_url_convertor

__all__ = ["DOTLESS", "LAYER", "SHA256"]


class _Pattern(Convertor[str]):
    def convert(self, value: str) -> str:
        return value

    def to_string(self, value: str) -> str:
        return value


DOTLESS = "dotless"
"""An id with no dot or slash (job and experiment ids are UUIDs)."""
SHA256 = "sha256"
"""64 lower-case hex digits (map ids are SHA-256 digests)."""
LAYER = "layer"
"""A layer id: ``lyr_`` and 32 hex digits (so ``/maps/{id}/layers/upload`` is not a layer)."""



class _Dotless(_Pattern):
    regex = "[^/.]+"


class _Sha256(_Pattern):
    regex = "[0-9a-f]{64}"


register_url_convertor(DOTLESS, _Dotless())
class _Layer(_Pattern):
    regex = "lyr_[0-9a-f]{32}"


register_url_convertor(SHA256, _Sha256())
register_url_convertor(LAYER, _Layer())
