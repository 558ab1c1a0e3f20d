"""The one configuration base and the one YAML loader every config of the project uses."""

from vfal.config.base import StrictModel
from vfal.config.loader import ConfigError, describe_errors, load_yaml_model, validate_model

__all__ = ["ConfigError", "StrictModel", "describe_errors", "load_yaml_model", "validate_model"]
