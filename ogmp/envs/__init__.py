"""Environments (in progress, issue 5): scenes of the biped on parkour tracks and dive platforms."""

from ogmp.envs.scene import Scene, platform_boxes, track_boxes

__all__ = ["Scene", "platform_boxes", "track_boxes"]
