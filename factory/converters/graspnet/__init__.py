"""GraspNet-1Billion (graspnetAPI layout) and SuctionNet-1Billion labels, in and out.

* :mod:`.layout` — the folder layout, file names and checked readers / writers of GraspNet's files;
* :mod:`.importer` — GraspNet → graspfactory (:func:`import_graspnet`);
* :mod:`.exporter` — graspfactory → GraspNet scene folders and grasp / suction arrays (:func:`export_graspnet`);
* :mod:`.dense_writer` — GraspNet's per-object dense grasp labels and per-scene collision labels;
* :mod:`.suctionnet` — SuctionNet's seal / wrench / collision label files.

``docs/CONVERTERS.md`` documents the layout, the frames and the score conventions.
"""

from graspfactory.factory.converters.checked_io import ConversionError
from graspfactory.factory.converters.graspnet.dense_writer import DenseLabelWriter, export_dense_labels
from graspfactory.factory.converters.graspnet.exporter import (
    GN_EVAL,
    MODEL_EDGE,
    WIDTH_CLEARANCE,
    export_grasp_frames,
    export_graspnet,
    graspnet_depth,
    graspnet_gripper_points,
    grasps_to_array,
    model_surface,
)
from graspfactory.factory.converters.graspnet.importer import import_graspnet, load_models
from graspfactory.factory.converters.graspnet.layout import (
    CAMERAS,
    GRASP_HEIGHT,
    NUM_ANGLES,
    NUM_DEPTHS,
    NUM_VIEWS,
    SUCTION_SOURCE_FIELDS,
    available_scenes,
    decode_grasp_grid,
    read_annotation_xml,
    read_grasp_array,
    read_meta,
    read_png,
    read_suction_array,
    scene_object_ids,
    write_annotation_xml,
    write_meta,
    write_png,
)
from graspfactory.factory.converters.graspnet.suctionnet import export_suctionnet_labels

__all__ = [
    "CAMERAS", "GN_EVAL", "GRASP_HEIGHT", "MODEL_EDGE", "NUM_ANGLES", "NUM_DEPTHS", "NUM_VIEWS", "SUCTION_SOURCE_FIELDS",
    "WIDTH_CLEARANCE", "ConversionError", "DenseLabelWriter", "available_scenes", "decode_grasp_grid",
    "export_dense_labels", "export_grasp_frames", "export_graspnet", "export_suctionnet_labels", "graspnet_depth",
    "graspnet_gripper_points", "grasps_to_array", "import_graspnet", "load_models", "model_surface",
    "read_annotation_xml", "read_grasp_array", "read_meta", "read_png", "read_suction_array", "scene_object_ids",
    "write_annotation_xml", "write_meta", "write_png",
]
