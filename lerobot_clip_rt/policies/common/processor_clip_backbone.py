"""The processor step CLIP-RT and CLIP-RT+ share: open_clip's own image preprocessing.

The camera image goes through open_clip's preprocessing for the chosen model (resize, centre
crop, CLIP mean/std), and the policies' normaliser leaves images alone (``normalization_mapping``
is IDENTITY), so LeRobot's ImageNet-stats default never applies.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import torch
import torchvision.transforms.v2.functional as TF
from lerobot.configs.types import PipelineFeatureType, PolicyFeature
from lerobot.processor import ObservationProcessorStep, ProcessorStepRegistry
from lerobot.utils.constants import OBS_IMAGES

from lerobot_clip_rt.backbone import image_preprocess_config
from lerobot_clip_rt.policies.common.configuration_clip_backbone import ClipBackboneConfig

_INTERPOLATION = {"bicubic": TF.InterpolationMode.BICUBIC, "bilinear": TF.InterpolationMode.BILINEAR}


@ProcessorStepRegistry.register(name="clip_rt_image_processor")
@dataclass
class ClipImageProcessorStep(ObservationProcessorStep):
    """open_clip's eval preprocessing on a batch of float images in [0, 1], (B, 3, H, W).

    ``image_key`` None takes the first camera (``observation.images.*``) of each observation,
    as the policy's ``camera_key`` takes the first image feature.
    """

    image_key: str | None
    size: int
    mean: tuple[float, float, float]
    std: tuple[float, float, float]
    interpolation: str = "bicubic"
    resize_mode: str = "shortest"

    def __post_init__(self) -> None:
        if self.resize_mode not in ("shortest", "squash"):
            raise ValueError(f"unsupported open_clip resize_mode '{self.resize_mode}' (shortest or squash)")
        if self.interpolation not in _INTERPOLATION:
            raise ValueError(f"unsupported interpolation '{self.interpolation}' ({', '.join(_INTERPOLATION)})")

    def _camera(self, keys: Any) -> str | None:
        if self.image_key is not None:
            return self.image_key
        return next((key for key in keys if key.startswith(f"{OBS_IMAGES}.")), None)

    def observation(self, observation: dict[str, Any]) -> dict[str, Any]:
        key = self._camera(observation)
        if key not in observation:
            raise KeyError(f"camera '{key or OBS_IMAGES + '.*'}' missing from the observation: {sorted(observation)}")
        image = observation[key]
        mode = _INTERPOLATION[self.interpolation]
        if self.resize_mode == "squash":
            image = TF.resize(image, [self.size, self.size], interpolation=mode, antialias=True)
        else:
            image = TF.resize(image, self.size, interpolation=mode, antialias=True)
            image = TF.center_crop(image, [self.size, self.size])
        mean = torch.tensor(self.mean, dtype=image.dtype, device=image.device).view(-1, 1, 1)
        std = torch.tensor(self.std, dtype=image.dtype, device=image.device).view(-1, 1, 1)
        observation[key] = (image.clamp(0, 1) - mean) / std
        return observation

    def get_config(self) -> dict[str, Any]:
        return {
            "image_key": self.image_key,
            "size": self.size,
            "mean": list(self.mean),
            "std": list(self.std),
            "interpolation": self.interpolation,
            "resize_mode": self.resize_mode,
        }

    def transform_features(
        self, features: dict[PipelineFeatureType, dict[str, PolicyFeature]]
    ) -> dict[PipelineFeatureType, dict[str, PolicyFeature]]:
        observation = features.get(PipelineFeatureType.OBSERVATION, {})
        key = self._camera(observation)
        if key in observation:
            feature = observation[key]
            observation[key] = PolicyFeature(type=feature.type, shape=(feature.shape[0], self.size, self.size))
        return features


def clip_image_step(config: ClipBackboneConfig) -> ClipImageProcessorStep:
    """The step for ``config``'s camera, with the preprocessing of its open_clip model and weights."""
    preprocess = image_preprocess_config(config.clip_model, config.clip_pretrained)
    return ClipImageProcessorStep(
        image_key=config.camera_key,
        size=int(preprocess.size if isinstance(preprocess.size, int) else preprocess.size[0]),
        mean=tuple(preprocess.mean),
        std=tuple(preprocess.std),
        interpolation=preprocess.interpolation,
        resize_mode=preprocess.resize_mode,
    )
