"""Converters between graspfactory datasets and public grasp datasets.

Formats: ACRONYM (:mod:`.acronym`), GraspNet-1Billion / SuctionNet (:mod:`.graspnet`), VGN / GIGA raw data
(:mod:`.vgn`), Contact-GraspNet scene contacts (:mod:`.contact_graspnet`). The gripper-frame mappings are in
:mod:`.frames`; the formats (importer, exporter, licence, command-line options) are the entries of the registry
:data:`.formats.FORMATS`, filled by :mod:`.convert`; bad input raises :class:`ConversionError` (a ``ValueError``) naming the file and the field.
``docs/CONVERTERS.md`` documents layouts, frames, score conventions and dataset licences.
"""

from graspfactory.factory.converters.checked_io import ConversionError

__all__ = ["ConversionError"]
