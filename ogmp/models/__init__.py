"""Robot models: Pinocchio-derived mass properties and the packaged biped MJCF."""

from .robot import RobotModel, biped_mjcf_path, load_biped, scaled_variant, symmetrised_variant

__all__ = ["RobotModel", "biped_mjcf_path", "load_biped", "scaled_variant", "symmetrised_variant"]
