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
Dynamic-parameter identification (docs/identification.md); needs scipy at run time.

``regressor``: the standard parameters pi and the regressor Y (f = Y pi + f_0), built
from the kernel itself; ``base``: the identifiable base parameters pi_b = K pi (QR with
column pivoting); ``wls``: weighted least squares with standard deviations;
``consistent``: the physically consistent fit, a semidefinite program (cvxpy with
Clarabel, imported on first use); ``estimate``: ``identify`` runs both; ``result``:
what it returns; ``excitation``: an optimised periodic multi-sine trajectory;
``identified_model``: back to a complete, validated model and its ROS 2 parameters
file; ``prediction``: the predicted force error of an estimate on a planned motion
(is the recording adequate for it?).
"""

from pm5dyn_ros.ident.base import analyse_regressor, base_parameters, BaseParameters
from pm5dyn_ros.ident.consistent import (
    consistent_estimate, ConsistentEstimate, ConsistentFitError,
)
from pm5dyn_ros.ident.estimate import identify
from pm5dyn_ros.ident.excitation import (
    design_excitation, ExcitationLimits, ExcitationTrajectory, trajectory_limits,
)
from pm5dyn_ros.ident.identified_model import (
    identified_parameters, IdentifiedParameters, parameters_yaml, wls_standard,
    write_parameters_file,
)
from pm5dyn_ros.ident.prediction import (
    DEFAULT_PREDICTION_LIMIT, predicted_error, PredictedError,
)
from pm5dyn_ros.ident.regressor import (
    IdentificationError, IdentificationErrorCode, model_with_parameters, NUM_STANDARD,
    PARAMETER_NAMES, Regressor, regressor, regressor_batch, STANDARD_PARAMETERS,
    standard_parameters, StandardParameter,
)
from pm5dyn_ros.ident.result import IdentificationResult
from pm5dyn_ros.ident.wls import (
    check_data, excitation_check, LegFactors, weighted_least_squares,
)

__all__ = [
    'analyse_regressor', 'base_parameters', 'BaseParameters', 'check_data',
    'DEFAULT_PREDICTION_LIMIT', 'predicted_error', 'PredictedError',
    'consistent_estimate', 'ConsistentEstimate', 'ConsistentFitError', 'design_excitation',
    'excitation_check', 'LegFactors',
    'ExcitationLimits', 'ExcitationTrajectory', 'identified_parameters',
    'IdentifiedParameters', 'identify', 'IdentificationError', 'IdentificationErrorCode',
    'IdentificationResult', 'model_with_parameters', 'NUM_STANDARD', 'PARAMETER_NAMES',
    'parameters_yaml', 'regressor', 'regressor_batch', 'Regressor', 'STANDARD_PARAMETERS',
    'StandardParameter', 'standard_parameters', 'trajectory_limits',
    'weighted_least_squares', 'wls_standard', 'write_parameters_file',
]
