"""Model registry: the names simulate(), the stepper and the node accept."""

from __future__ import annotations

from .approximation import ApproximationModel, RotatedApproximationModel
from .model_base import Model
from .params import MassProperties, Slope, VehicleParams
from .suggested import SuggestedModel
from .suggested_kkt import SuggestedKKTModel

MODELS: dict[str, type[Model]] = {
    cls.name: cls
    for cls in (SuggestedModel, SuggestedKKTModel, ApproximationModel, RotatedApproximationModel)
}


def make_model(params: VehicleParams, model: str, mass_properties: MassProperties | None = None,
               slope: Slope | None = None) -> Model:
    """The model called ``model`` for these parameters (mass properties: the parameters' unless
    given; slope: flat unless given); ValueError naming the choices otherwise."""
    if not isinstance(params, VehicleParams):
        raise TypeError(f'params must be a VehicleParams, got {type(params).__name__}')
    try:
        cls = MODELS[model]
    except (KeyError, TypeError):
        raise ValueError(f'unknown model {model!r}; choose one of {sorted(MODELS)}') from None
    return cls(params, mass_properties, slope)
