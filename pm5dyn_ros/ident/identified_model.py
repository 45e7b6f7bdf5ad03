# Copyright 2026 pm5dyn_ros contributors
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.
"""
From an identification result back to a complete, validated model and its YAML file.

A base parameter estimate fixes only K pi. A complete standard vector pi needs a choice
in the null space of K; two are offered (docs/identification.md section 5):

- ``source='consistent'`` (default): the physically consistent estimate
  (``consistent.consistent_estimate``), whose unseen parameters stay near CAD and move
  only where consistency needs it, with the inactive inertia elements it chose;
- ``source='wls'``: the WLS estimate with every unseen standard parameter (a dependent
  or zero column) at its CAD value and the independent ones solved from
  pi_1 = pi_b - beta pi_2,cad. It may not be physically consistent (then the model is
  rejected with INCONSISTENT_MODEL).

pi is converted to the ``Model`` fields (``regressor.model_with_parameters``). The
inertia elements with no effect on the forces come from the consistent fit, or (WLS)
are scaled with the one that acts, so a tensor keeps its CAD shape: the UPS bodies' I_zz
with their transverse inertia, the base cross's whole tensor with its I_xx. The result
is checked by ``model_from_parameters`` (every rule, the home pose included), and
written as a ROS 2 parameters file that ``model_from_yaml`` loads back equal.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Dict, List, Mapping, Optional, Tuple, Union

import numpy as np
from pm5dyn_ros.core import (
    Body, Model, model_from_parameters, MODEL_PARAMETERS, model_parameters, ModelError,
)
from pm5dyn_ros.ident.consistent import INACTIVE
from pm5dyn_ros.ident.estimate import moved_parameters
from pm5dyn_ros.ident.regressor import (
    IdentificationError, IdentificationErrorCode, model_with_parameters, PARAMETER_NAMES,
)
from pm5dyn_ros.ident.result import IdentificationResult
import yaml


@dataclass(frozen=True, eq=False)
class IdentifiedParameters:
    """
    A complete model parameter set from an identification.

    ``parameters``: every ``MODEL_PARAMETERS`` name -> value (floats, tuples of floats),
    ready for ``model_from_parameters`` / ``write_parameters_file``. ``identified``:
    the model parameters that depend on a base parameter (the data set them);
    ``kept_cad``: the inertial parameters the data cannot see that keep their CAD value
    (within MOVED_TOLERANCE); ``moved``: those the data cannot see that left CAD (the
    consistent estimate's prior lets them move a little, or where consistency needs);
    ``fixed``: the parameters identification does not touch (geometry, gravity, the
    Coulomb smoothing velocity, screw leads). ``standard`` (P,) is the pi used, and
    ``source`` 'consistent' or 'wls'. ``model`` is the validated Model.
    """

    parameters: Dict[str, Any]
    identified: Tuple[str, ...]
    kept_cad: Tuple[str, ...]
    moved: Tuple[str, ...]
    fixed: Tuple[str, ...]
    standard: np.ndarray
    source: str
    model: Model


def model_parameter_of(standard_name: str) -> str:
    """Return the model parameter (dotted name) that standard parameter sets."""
    body, element = standard_name.split('.')
    if body.startswith('leg'):
        return f'model.actuators.{element}'
    if element == 'm':
        return f'model.{body}.mass'
    if element.startswith('mc_'):
        return 'model.platform.com'
    if element == 'ml':
        return f'model.{body}.com_offset'
    return f'model.{body}.inertia'


def complete_model(cad: Model, pi: np.ndarray,
                   inactive: Optional[Mapping[str, float]] = None) -> Model:
    """
    Return ``cad`` with the fields of pi and the inactive inertia elements (unchecked).

    ``inactive`` maps ``consistent.INACTIVE_NAMES`` to values (the consistent fit's).
    Without it the UPS bodies' I_zz is scaled with their transverse inertia about the
    CoM, the base cross's whole tensor with its I_xx, so triangle inequality and
    positive definiteness carry over from CAD.
    """
    model = model_with_parameters(cad, pi)
    if inactive is not None:
        values: Dict[str, List[float]] = {}
        for name, body, k in INACTIVE:
            values.setdefault(body, list(getattr(model, body).inertia))[k] = inactive[name]
        return replace(model, **{body: replace(getattr(model, body), inertia=tuple(v))
                                 for body, v in values.items()})
    fields: Dict[str, Body] = {}
    for name in ('ups_cylinder', 'ups_piston'):
        new, old = getattr(model, name), getattr(cad, name)
        ratio = new.inertia[0] / old.inertia[0]
        fields[name] = Body(new.mass, (new.inertia[0], new.inertia[1], old.inertia[2] * ratio,
                                       0.0, 0.0, 0.0), new.com_offset)
    new, old = model.upu_base_cross, cad.upu_base_cross
    ratio = new.inertia[0] / old.inertia[0]
    fields['upu_base_cross'] = Body(new.mass, (new.inertia[0],
                                               *(v * ratio for v in old.inertia[1:])),
                                    new.com_offset)
    return replace(model, **fields)  # type: ignore[arg-type]


def wls_standard(result: IdentificationResult) -> np.ndarray:
    """Return pi with the unseen parameters at CAD and pi_1 = pi_b - beta pi_2,cad."""
    base = result.base
    pi = result.standard_cad.copy()
    dep = list(base.dependent)
    pi[list(base.independent)] = result.estimate - (base.beta @ pi[dep] if dep else 0.0)
    return pi


def identified_parameters(result: IdentificationResult, cad: Model,
                          source: str = 'consistent') -> IdentifiedParameters:
    """
    Return the complete, validated parameter set of an identification.

    ``cad`` is the model the identification used. Raises IdentificationError
    INCONSISTENT_MODEL when the values do not give a valid model (the message has the
    ModelError's parameter and reason).
    """
    inactive = None
    if source == 'consistent':
        if result.consistent_error is not None:
            raise result.consistent_error
        if result.consistent is None:
            raise ValueError("source='consistent' needs identify(..., consistent=True)")
        pi, inactive = result.consistent.standard, result.consistent.inactive
    elif source == 'wls':
        pi = wls_standard(result)
    else:
        raise ValueError(f"source must be 'consistent' or 'wls', got {source!r}")
    try:
        params = _floats(model_parameters(complete_model(cad, pi, inactive)))
        model = model_from_parameters(params)
    except (ModelError, ZeroDivisionError) as exc:
        raise IdentificationError(
            IdentificationErrorCode.INCONSISTENT_MODEL,
            f'the {source} estimate is not a valid model: {exc}') from None
    seen = set(result.base.independent)
    identified = sorted({model_parameter_of(PARAMETER_NAMES[j]) for j in seen})
    touched = sorted({model_parameter_of(n) for n in PARAMETER_NAMES})
    moved = sorted({model_parameter_of(n) for n in
                    moved_parameters(result.base, pi, result.standard_cad)} - set(identified))
    kept = [n for n in touched if n not in identified and n not in moved]
    fixed = [n for n in MODEL_PARAMETERS if n not in touched]
    return IdentifiedParameters(params, tuple(identified), tuple(kept), tuple(moved),
                                tuple(fixed), np.asarray(pi, dtype=np.float64), source,
                                model)


def _floats(params: Mapping[str, Any]) -> Dict[str, Any]:
    """Return the values as Python floats / tuples of floats (ROS 2 double types)."""
    out: Dict[str, Any] = {}
    for name, value in params.items():
        if isinstance(value, (tuple, list, np.ndarray)):
            out[name] = tuple(float(v) for v in value)
        elif isinstance(value, (bool, str)):
            out[name] = value
        else:
            out[name] = float(value)
    return out


def nested_parameters(params: Mapping[str, Any]) -> Dict[str, Any]:
    """Return dotted names nested as ROS 2 parameters files write them."""
    tree: Dict[str, Any] = {}
    for name, value in params.items():
        node = tree
        *path, leaf = name.split('.')
        for part in path:
            node = node.setdefault(part, {})
        node[leaf] = list(value) if isinstance(value, tuple) else value
    return tree


def parameters_yaml(params: Mapping[str, Any], node_name: str = 'dynamics_node',
                    comment: Union[str, List[str]] = '') -> str:
    """
    Return a ROS 2 parameters file: ``node_name: ros__parameters: model: ...``.

    Floats are written as floats (``1.0``, ``1.0e-05``), arrays inline; ``comment``
    lines go on top as ``#`` comments.
    """
    lines = comment.splitlines() if isinstance(comment, str) else list(comment)
    head = ''.join(f'# {line}\n' if line else '#\n' for line in lines)
    doc = {node_name: {'ros__parameters': nested_parameters(_floats(params))}}
    return head + yaml.safe_dump(doc, default_flow_style=None, sort_keys=False, width=99)


def write_parameters_file(path: Union[str, Path], params: Mapping[str, Any],
                          node_name: str = 'dynamics_node',
                          comment: Union[str, List[str]] = '') -> Path:
    """Write ``parameters_yaml(params, node_name, comment)`` to ``path``; return it."""
    path = Path(path)
    path.write_text(parameters_yaml(params, node_name, comment))
    return path
