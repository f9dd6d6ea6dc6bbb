"""Parameter sets of Zhang (2014), loaded from the TOML files in ``params/``.

Each dissertation table has one TOML file and one frozen dataclass:

- ``"motorcycle"``: ``table_2_1_motorcycle.toml`` -> :class:`MotorcycleParams`
- ``"coupled_tire"``: ``sec_2_6_1_coupled_tire.toml`` -> :class:`CoupledTireParams`
- ``"bikebot"``: ``table_3_1_bikebot.toml`` -> :class:`BikebotParams`
- ``"psecr"``: ``table_4_1_psecr.toml`` -> :class:`PSECRParams`
- ``"beam_spring"``: ``table_4_2_beam_spring.toml`` -> :class:`BeamSpringParams`
- ``"rider_sensing"``: ``table_5_1_rider_sensing.toml`` -> :class:`RiderSensingParams`
- ``"rider_bicycle"``: ``table_6_1_rider_bicycle.toml`` -> :class:`RiderBicycleParams`

Modules
-------
schema
    :class:`ParamSet` (validation, units, provenance), the field declaration
    ``param``, :class:`Relation`, :class:`ParamInfo` and the message texts.
sets
    The seven dataclasses; every field declared once (unit, range, meaning).
loader
    :func:`load` (TOML -> SI, validated, with provenance), the registry of
    the packaged files, :data:`PARAMS_DIR`.

Every dataclass field is in SI units with angles in radians. Provenance
(printed value and unit, source, note) is kept in a read-only mapping beside
the fields, never as a field, so that code iterating
:func:`dataclasses.fields` or :meth:`ParamSet.as_dict` only ever sees plain
numbers.
"""

from singletrack.models.params.loader import (
    PARAMS_DIR,
    available_param_sets,
    coupled_tire_params,
    load,
    load_params,
    motorcycle_params,
)
from singletrack.models.params.schema import ParamInfo, ParamSet, Relation
from singletrack.models.params.sets import (
    BeamSpringParams,
    BikebotParams,
    CoupledTireParams,
    MotorcycleParams,
    PSECRParams,
    RiderBicycleParams,
    RiderSensingParams,
)

__all__ = [
    "PARAMS_DIR",
    "ParamInfo",
    "Relation",
    "ParamSet",
    "MotorcycleParams",
    "CoupledTireParams",
    "BikebotParams",
    "PSECRParams",
    "BeamSpringParams",
    "RiderSensingParams",
    "RiderBicycleParams",
    "available_param_sets",
    "load",
    "load_params",
    "motorcycle_params",
    "coupled_tire_params",
]
