"""Controller parameters from keyword arguments."""

import pytest

from controller import DLSController, InvalidParameterError, QPController
from controller.dls import DLSParams
from controller.params import build_params
from controller.qp import QPParams


@pytest.mark.parametrize(
    "make, typo, says",
    [
        (QPController, {"dampin": 0.01}, "unknown QP parameter 'dampin'; QPParams has solver"),
        (DLSController, {"lamda": 0.05}, "unknown DLS parameter 'lamda'; DLSParams has damping"),
    ],
)
def test_an_unknown_parameter_names_itself_and_the_known_ones(panda, make, typo, says):
    with pytest.raises(InvalidParameterError, match=says):
        make(panda, **typo)


def test_known_parameters_reach_the_dataclass_and_its_checks():
    assert build_params(QPParams, "QP", damping=0.01).damping == 0.01
    assert build_params(DLSParams, "DLS", clip_to_limits=True).clip_to_limits
    with pytest.raises(InvalidParameterError, match="damping"):
        build_params(QPParams, "QP", damping=-1.0)  # the dataclass's own check still runs
