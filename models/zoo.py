"""Imports every model family so that each registers itself in :data:`models.base.MODELS`.

``models.registry.build_model`` / ``list_models`` import this module; import it yourself before
``MODELS.get(name)``. Each family registers in its package ``__init__`` via ``MODELS.add(name, builder)``.
"""

import models.baselines  # noqa: F401  antipodal, random
import models.cgt  # noqa: F401  Contact-GraspTransformer (PTv3 backbone)
import models.contact_graspnet  # noqa: F401
import models.grconvnet  # noqa: F401
import models.sgsin  # noqa: F401
import models.transcnn  # noqa: F401
import models.vgn  # noqa: F401
