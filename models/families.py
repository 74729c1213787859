"""Imports every model family so that each registers itself in :data:`graspfactory.models.base.MODELS`.

:mod:`graspfactory.models.registry` (``build_model`` / ``list_models``) imports this module; import it
yourself before ``MODELS.get(name)``. Each family registers once, in its package ``__init__``, via
``MODELS.add(name, builder)``; no family imports this module or the registry.
"""

import graspfactory.models.baselines  # noqa: F401  antipodal, random
import graspfactory.models.cgt  # noqa: F401  Contact-GraspTransformer (PTv3 backbone)
import graspfactory.models.contact_graspnet  # noqa: F401
import graspfactory.models.grconvnet  # noqa: F401
import graspfactory.models.sgsin  # noqa: F401
import graspfactory.models.transcnn  # noqa: F401
import graspfactory.models.vgn  # noqa: F401
