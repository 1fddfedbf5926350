"""The mode encoder: oracle references → a low-dimensional latent mode space (paper Fig. 2c)."""

from ogmp.encoder.dataset import FEATURE_NAMES, ModeDataset, build_dataset, initial_states, reference_features
from ogmp.encoder.model import ModeEncoder
from ogmp.encoder.train import EncoderConfig, TrainedEncoder, load_encoder, save_encoder, train_encoder

__all__ = [
    "FEATURE_NAMES",
    "EncoderConfig",
    "ModeDataset",
    "ModeEncoder",
    "TrainedEncoder",
    "build_dataset",
    "initial_states",
    "load_encoder",
    "reference_features",
    "save_encoder",
    "train_encoder",
]
