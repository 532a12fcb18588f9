"""The measured-data format, shared with calibration: re-exported from :mod:`fjfsim.measured`."""

from fjfsim.measured import (DataError, Dataset, MeasuredCondition, check_conditions, dataset_from_mapping,
                             dataset_to_mapping, load_dataset, scene_config, scene_observables, shipped_path)

__all__ = ["DataError", "Dataset", "MeasuredCondition", "check_conditions", "dataset_from_mapping",
           "dataset_to_mapping", "load_dataset", "scene_config", "scene_observables", "shipped_path"]
