"""The one registry of the engine's named parameters.

Each entry ties a short name (what ``stability --sweep``, ``fl.Sweep`` and the setup's
``fit.free`` say) to its setup key under ``engine`` (what a setup file says), its unit, the
``EngineParams`` field it sets (what the model computes with) and a description. The setup
schema (``setupfile.Fit.free``), the stability sweeps (``fpse_lab.app.stability``) and the
engine fit (``fpse_lab.analysis.fit``, ``fpse_lab.app.fit``) all read their names from here.

How a setup value becomes the field's value:

- ``"same"``: the field is the setup value (``linear_damping`` -> ``f_l`` in N s/m);
- ``"factor"``: the field is proportional to the setup value, the constant coming from the rest
  of the setup (a magnet's ``strength_factor`` multiplies the force constant pi mu0 M^2 R^4 / 4
  computed from B0 and R, ``c_mag_p``);
- ``"derived"``: the field follows from the setup value through other keys (a rod diameter
  gives the area ``a_r``, an added mass the total mass); only the setup can apply it.

``temperature_difference_k`` is the one name that is not a setup key: it sets
``hot_temperature_k`` to ``cold_temperature_k + value``.

This module imports nothing from the project: the setup schema and every layer can use it.

Examples
--------
>>> from fpse_lab.parameters import PARAMETERS, FIT_PARAMETERS
>>> PARAMETERS["linear_damping"].key
('load', 'linear_damping_n_s_per_m')
>>> PARAMETERS["linear_damping"].field, PARAMETERS["linear_damping"].unit
('f_l', 'N s/m')
>>> "gas_stiffness_factor" in FIT_PARAMETERS
True
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal


@dataclass(frozen=True)
class Parameter:
    """One named engine parameter (see the module docstring)."""

    name: str
    key: tuple[str, ...]  # setup key path under ``engine``; () for a derived name
    unit: str  # "1" for a pure number
    field: str  # the EngineParams field it sets
    description: str
    mapping: Literal["same", "factor", "derived"] = "same"
    fit: bool = False  # may be a ``fit.free`` parameter of ``identify --fit``
    lower: float = -math.inf  # physical lower bound (the fit's bound; the schema checks the setup)

    @property
    def setup_key(self) -> str:
        """The dotted setup key, e.g. ``engine.load.linear_damping_n_s_per_m``."""
        return "engine." + ".".join(self.key) if self.key else self.name


def _p(name, key, unit, field, description, mapping="same", fit=False, lower=-math.inf) -> Parameter:
    return Parameter(name, tuple(key.split(".")) if key else (), unit, field, description, mapping, fit, lower)


#: Every named parameter, in the order help texts list them.
PARAMETERS: dict[str, Parameter] = {p.name: p for p in (
    _p("hot_temperature_k", "hot_temperature_k", "K", "t_h", "hot-end temperature T_h", lower=0.0),
    _p("temperature_difference_k", "", "K", "t_h", "T_h - T_k (sets hot_temperature_k = cold_temperature_k + value)",
       mapping="derived"),
    _p("cold_temperature_k", "cold_temperature_k", "K", "t_k", "cold-end temperature T_k", lower=0.0),
    _p("mean_pressure_pa", "mean_pressure_pa", "Pa", "p_m", "mean pressure P_m", lower=0.0),
    _p("linear_damping", "load.linear_damping_n_s_per_m", "N s/m", "f_l", "load f_l on the piston (eq. 4.3)",
       fit=True, lower=0.0),
    _p("cubic_damping", "load.cubic_damping_n_s_per_m3", "N s/m^3", "f_c", "cubic load f_c x_p^2 on the piston",
       fit=True, lower=0.0),
    _p("head_loss", "cooler.head_loss", "1", "k_h", "cooler head-loss coefficient k_h (eq. 2.33)", fit=True, lower=0.0),
    _p("gas_stiffness_factor", "effective.gas_stiffness_factor", "1", "phi",
       "share phi of the Schmidt pressure force acting on the piston (effective)", fit=True, lower=0.0),
    _p("extra_stiffness", "effective.extra_stiffness_n_per_m", "N/m", "k_x",
       "linear spring k_x on the piston about equilibrium (effective)", fit=True),
    _p("displacer_friction", "displacer_friction_n_s_per_m", "N s/m", "c_d", "linear friction c_d on the displacer",
       lower=0.0),
    _p("rod_diameter", "rod.diameter_m", "m", "a_r", "displacer rod diameter (eq. 2.25-2.30; area a_r)",
       mapping="derived", lower=0.0),
    _p("piston_magnet_strength", "piston.magnet.strength_factor", "1", "c_mag_p",
       "factor on the piston magnets' M^2 R^4 (eq. 4.38)", mapping="factor", fit=True, lower=1e-6),
    _p("displacer_magnet_strength", "displacer.magnet.strength_factor", "1", "c_mag_d",
       "factor on the displacer magnets' M^2 R^4 (eq. 4.38)", mapping="factor", fit=True, lower=1e-6),
    _p("piston_added_mass", "piston.added_mass_kg", "kg", "m_p", "mass carried with the piston (m_pa)",
       mapping="derived", lower=0.0),
    _p("displacer_added_mass", "displacer.added_mass_kg", "kg", "m_d", "mass carried with the displacer (m_da)",
       mapping="derived", lower=0.0),
    _p("expansion_volume", "expansion_volume_m3", "m^3", "v_em", "mean expansion volume V_em", lower=0.0),
    _p("compression_volume", "compression_volume_m3", "m^3", "v_cm", "mean compression volume V_cm", lower=0.0),
)}

#: The names ``fit.free`` accepts, in registry order (the setup schema's ``Literal``).
FIT_PARAMETERS: tuple[str, ...] = tuple(n for n, p in PARAMETERS.items() if p.fit)
