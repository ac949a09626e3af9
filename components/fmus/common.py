"""What every FMU of the heading loop shares: its metadata and default experiment, and a
component's own nominal model as parameters (``nominal_model_variables``, ``nominal_model``)."""
from __future__ import annotations

from pythonfmu import DefaultExperiment

from ..fmukit.slave import ModelSlave
from ..fmukit.variables import construct, parameters_of
from ..models.physics import ParameterError, VehicleModel

ACTUATOR_LIMITS = ("delta_max", "delta_rate_max", "u_bow_max", "u_bow_rate_max")


class AuvSlave(ModelSlave):
    """Base of every FMU of the heading loop."""
    author = "AUV heading co-simulation contributors"
    license = "MIT"
    version = "0.1.0"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=80.0, step_size=0.01)


def nominal_name(field: str) -> str:
    """FMU name of a nominal-model field: the limits keep their names, the rest get '_hat'."""
    return field if field in ACTUATOR_LIMITS else field + "_hat"


def nominal_model_variables(fields: tuple[str, ...]):
    """Parameters of a component's own nominal model; ``fields`` are VehicleModel fields."""
    return parameters_of(VehicleModel, only=fields, rename=nominal_name, prefix="Nominal model: ")


def nominal_model(slave, fields: tuple[str, ...]) -> VehicleModel:
    """The component's own VehicleModel from the parameters nominal_model_variables declared; a
    refusal names the parameter as the FMU calls it (m33_hat, not m33)."""
    model = construct(VehicleModel, slave, only=fields, rename=nominal_name)
    try:
        model.validate()
    except ParameterError as err:
        raise err.renamed(nominal_name(err.name)) from None
    return model
