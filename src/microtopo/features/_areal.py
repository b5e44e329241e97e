"""ISO 25178-2 areal height parameters per block (beyond the paper)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..errors import InputError
from . import _kernels
from ._base import ChannelBlocks, Feature

__all__ = ["AREAL_PARAMETERS", "Areal", "height_parameters"]

#: The height parameters, in output order.
AREAL_PARAMETERS = ("Sa", "Sq", "Ssk", "Sku", "Sp", "Sv", "Sz")
#: Representations whose values are depths (positive downward).
DEPTH_LIKE = ("topography", "depth")


def height_parameters(z: NDArray[np.floating]) -> dict[str, float]:
    """The ISO 25178-2 height parameters (:data:`AREAL_PARAMETERS`) of the finite values
    of a whole surface ``z`` (heights upward), as the block feature computes them.

    Examples
    --------
    >>> round(height_parameters(np.array([[1.0, -1.0], [1.0, -1.0]]))["Sq"], 6)
    1.0
    """
    out = np.empty(len(AREAL_PARAMETERS), dtype=np.float64)
    values = np.ascontiguousarray(z, dtype=np.float64)
    _kernels.height_parameters(values, 0, 0, values.shape[0], values.shape[1], 1.0, out)
    return dict(zip(AREAL_PARAMETERS, out.tolist(), strict=True))


@dataclass(frozen=True)
class Areal(Feature):
    """ISO 25178 height parameters of the block: Sa, Sq, Ssk, Sku, Sp, Sv, Sz.

    Computed on the topography T (``representation="topography"``; ``"depth"`` works too)
    over the block's finite pixels. T is already the scale-limited surface (the form is
    the Gaussian D^ removed by the extraction); within a block the heights are taken
    about their mean, and upward, as ISO defines them: ``z = -(T - mean(T))`` (T is
    positive in valleys). Sa = mean |z|, Sq = rms z, Ssk = mean z^3 / Sq^3,
    Sku = mean z^4 / Sq^4, Sp = max z, Sv = -min z, Sz = Sp + Sv. Ssk and Sku are NaN on
    a perfectly flat block (Sq = 0). For a sinusoid of amplitude A over whole periods,
    Sa = 2A/pi and Sq = A/sqrt(2).

    Examples
    --------
    >>> Areal().value_names()
    ['Sa', 'Sq', 'Ssk', 'Sku', 'Sp', 'Sv', 'Sz']
    """

    name = "areal"

    def value_names(self) -> list[str]:
        return list(AREAL_PARAMETERS)

    def check(self, block_px: int, representation: str) -> None:
        if representation not in DEPTH_LIKE:
            raise InputError(
                f"the ISO 25178 height parameters need heights: use "
                f"representation='topography' (or 'depth'), not {representation!r}"
            )

    def compute(self, blocks: ChannelBlocks) -> NDArray[np.float64]:
        out = np.empty((blocks.n, len(AREAL_PARAMETERS)), dtype=np.float64)
        _kernels.areal_parameters(blocks.values, blocks.origins, blocks.size, out)
        return out
