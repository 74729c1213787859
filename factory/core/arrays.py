"""Array aliases used in signatures. Shapes, units and frames are stated in each docstring."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

F32 = NDArray[np.float32]
F64 = NDArray[np.float64]
I32 = NDArray[np.int32]
I64 = NDArray[np.int64]
Bool = NDArray[np.bool_]
U8 = NDArray[np.uint8]

Points = NDArray[np.floating]  # (N, 3)
Transform = NDArray[np.float64]  # (4, 4) homogeneous, maps child-frame coordinates to parent frame
Transforms = NDArray[np.float64]  # (N, 4, 4)
